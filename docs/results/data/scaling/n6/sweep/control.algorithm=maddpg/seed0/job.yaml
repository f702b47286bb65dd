status: done
command: train
point:
- control.algorithm=maddpg
seed: 0
seconds: 1283.1
