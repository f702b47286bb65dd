status: done
command: train
point:
- control.algorithm=gn_maddpg
seed: 1
seconds: 1343.9
