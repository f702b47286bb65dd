status: done
command: train
point:
- control.algorithm=ddpg
seed: 0
seconds: 1090.9
