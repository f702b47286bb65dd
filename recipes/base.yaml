# Settings shared by the shipped recipes. Every key is documented in docs/recipes.md.
seed: 0
device: cpu
env:
  task: simple_spread
  backend: pettingzoo
  num_envs: 1
  max_steps: 25
logger:
  backends: []
  wandb:
    mode: auto
    project: marl_gn
