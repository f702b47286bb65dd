# GN-MADDPG on Cooperative Navigation (simple_spread) with 3 agents on the quickstart's schedule and
# openai/maddpg's learning settings: the quickstart before issue 22, kept so that the rows of
# docs/results.md measured with it (Fig. 6 with the paper's method, the scaling study) can be made
# again, and the base of the paper-faithful pretrained recipes. Each critic sees its own
# observation and action and the GN embedding E_i of all agents' node states; the GN module is
# trained with the critics. Compared with the openai/maddpg settings (marl_gn/recipes/spread_gn_maddpg.yaml)
# it collects from 8 environments at once and makes 4x more updates per frame.
summary: "GN-MADDPG with openai/maddpg's settings (the paper's method), 3 agents, 260k frames"
env:
  num_agents: 3
  num_envs: 8
control:
  algorithm: gn_maddpg
  share_params: true
  policy_sees_embedding: true
  # lr 1e-3 for the GN module: at the critics' 1e-2 it diverged on this machine (docs/results.md)
  embedding: {mode: joint, hidden_size: 8, lr: 0.001}
  total_frames: 260000
  frames_per_batch: 200
  updates_per_batch: 8
  batch_size: 512
  warmup_frames: 5000
  actor_lr: 0.01
  critic_lr: 0.01
  actor_reg: 0.001
  replay: {size: 200000}
  exploration: {kind: gaussian, sigma_init: 0.3, sigma_end: 0.05, annealing_frames: 150000}
  eval: {every_frames: 20000, episodes: 20}
  checkpoint: {every_frames: 50000}
