name: spread_n6_curriculum
summary: 'Curriculum N = 3 -> 6 in one folder: the quickstart, then spread_n6 for
  50k frames'
seed: 1
deterministic: false
device: cpu
threads: 1
env:
  task: simple_spread
  num_agents: 6
  backend: torch
  num_envs: 8
  max_steps: 25
  task_kwargs:
    credit: difference
logger:
  backends: []
  wandb:
    mode: auto
    project: marl_gn
    entity: null
    group: null
    tags: []
  console: false
run:
  root: runs
  dir: runs/tuning/n30_curriculum/gn_maddpg/seed1/curriculum/curriculum
control:
  algorithm: gn_maddpg
  action: tanh
  actor_update: own
  policy_sees_embedding: true
  policy_obs: local
  local_obs:
    landmarks: 3
    agents: 2
  critic_obs: local
  entity:
    block: attention
    size: 32
    hidden_features: 32
    landmarks: null
    agents: null
  share_params: true
  network:
    num_cells: 64
    depth: 2
    layer_norm: false
  agent_id: false
  embedding:
    mode: joint
    checkpoint: null
    inputs: null
    hidden_size: 8
    hidden_features: 8
    num_steps: 1
    graph: full
    k: 4
    radius: 0.5
    edge_features: false
    lr: 0.001
    pretrain:
      recipe: null
      overrides: []
      expert: null
      expert_overrides: []
    aux_weight: 0.0
    normalize: none
  exploration:
    kind: gaussian
    sigma_init: 0.3
    sigma_end: 0.05
    annealing_frames: 30000
  replay:
    size: 200000
    prioritized: false
    alpha: 0.6
    beta: 0.4
  total_frames: 50000
  frames_per_batch: 200
  updates_per_batch: 8
  batch_size: 512
  warmup_frames: 5000
  imitation:
    policy: null
    frames: 20000
    noise: 0.1
    updates: 2000
    batch_size: 512
    lr: 0.001
  curriculum:
    recipe: quickstart
    overrides: []
  init_from: null
  actor_lr: 0.01
  critic_lr: 0.01
  lr_reference_agents: null
  lr_agents_power: 0.5
  lr_schedule: constant
  lr_end_factor: 0.1
  adam_eps: 1.0e-08
  gamma: 0.95
  n_step: 1
  reward_scale: 1.0
  return_norm: none
  tau: 0.01
  actor_reg: 0.001
  max_grad_norm: 0.5
  td3:
    twin_critics: true
    target_noise: 0.1
    target_noise_clip: 0.25
    policy_delay: 2
  model:
    kind: none
    horizon: 0
    checkpoint: null
    train: true
    lr: 0.001
    warmup_updates: 0
    hidden_size: 32
    num_layers: 2
  compile: false
  log_every_frames: 5000
  eval:
    every_frames: 10000
    episodes: 20
    seed: 1000000
    video: false
    video_episodes: 1
    final_episodes: 100
  checkpoint:
    every_frames: 50000
    save_buffer: false
    keep_free_mb: 100.0
predict:
  target: state
  inputs: node_state
  model:
    name: gn
    hidden_size: 8
    num_layers: 2
    message_passing_steps: 1
    aggregation: sum
    edge_features: false
  policy: random
  expert: null
  iterations: 100000
  batch_size: 200
  window: 1
  train_protocol: one_step
  lr: 0.001
  grad_clip: null
  refresh_every: 100
  episodes_per_refresh: 16
  eval_episodes: 32
  eval_seed: 1000003
  horizon: 100
  eval_every: 1000
  log_every: 100
  checkpoint_every: 5000
  progress: true
