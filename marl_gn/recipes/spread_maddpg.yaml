# MADDPG (Lowe et al. 2017) on Cooperative Navigation: every critic sees all observations and
# actions. Settings of openai/maddpg (60,000 episodes). N by override: env.num_agents=10.
summary: "MADDPG (Lowe et al. 2017) with openai/maddpg's settings, 3 agents, 1.5M frames"
env:
  task: simple_spread
  num_agents: 3
control:
  algorithm: maddpg
  share_params: false
  network: {num_cells: 64, depth: 2}
  total_frames: 1500000
  frames_per_batch: 100
  updates_per_batch: 1
  batch_size: 1024
  warmup_frames: 25600
  actor_lr: 0.01
  critic_lr: 0.01
  gamma: 0.95
  tau: 0.01
  actor_reg: 0.001
  max_grad_norm: 0.5
  replay: {size: 1000000}
  exploration: {kind: gaussian, sigma_init: 0.3, sigma_end: 0.05, annealing_frames: 1000000}
  eval: {every_frames: 50000, episodes: 20}
