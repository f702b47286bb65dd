status: done
command: train
point:
- control.algorithm=ddpg
seed: 1
seconds: 1091.7
