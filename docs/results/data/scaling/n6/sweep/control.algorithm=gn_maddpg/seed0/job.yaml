status: done
command: train
point:
- control.algorithm=gn_maddpg
seed: 0
seconds: 1351.3
