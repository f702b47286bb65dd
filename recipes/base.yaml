# Settings shared by the shipped recipes. Every key is documented in docs/recipes.md.
seed: 0
device: cpu
env:
  task: simple_spread
  # mpe2's tasks as a batched torch simulator, step for step mpe2's (docs/envs.md); pettingzoo
  # runs mpe2 itself, the reference
  backend: torch
  num_envs: 1
  max_steps: 25
logger:
  backends: []
  wandb:
    mode: auto
    project: marl_gn
