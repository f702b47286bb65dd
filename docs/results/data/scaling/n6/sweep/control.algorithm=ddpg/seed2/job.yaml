status: done
command: train
point:
- control.algorithm=ddpg
seed: 2
seconds: 1085.0
