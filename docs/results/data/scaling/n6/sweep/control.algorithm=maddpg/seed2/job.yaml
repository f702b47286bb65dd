status: done
command: train
point:
- control.algorithm=maddpg
seed: 2
seconds: 1271.2
