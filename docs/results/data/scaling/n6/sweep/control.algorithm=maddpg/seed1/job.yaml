status: done
command: train
point:
- control.algorithm=maddpg
seed: 1
seconds: 1262.8
