recipe: quickstart
recipe_path: /tmp/snap/recipes/quickstart.yaml
command: train
seeds:
- 0
- 1
- 2
grid:
  control.algorithm:
  - ddpg
  - maddpg
  - gn_maddpg
overrides:
- env.num_agents=6
- control.total_frames=100000
- control.eval.every_frames=10000
- control.exploration.annealing_frames=60000
- control.checkpoint.every_frames=100000
- threads=1
- logger.console=false
launcher: submitit_local
jobs: null
hydra: []
progress: true
created: '2026-12-15T05:53:22'
