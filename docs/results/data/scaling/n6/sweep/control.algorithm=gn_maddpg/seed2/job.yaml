status: done
command: train
point:
- control.algorithm=gn_maddpg
seed: 2
seconds: 1346.0
