# Cooperative Navigation (simple_spread) with 10 agents: spread_n6's settings (GN-MADDPG, the
# tuned settings, difference rewards, critics on the local view; docs/results.md, "Do the agents
# learn at 6, 10 and 30 agents?") on the N = 10 schedule: 150k frames, ten evaluations, noise
# annealed over 90k, 8-10 minutes on 2 CPU cores, then the 100-episode final evaluation: 0.81
# [0.78, 0.86] over seeds 0-2, above the scripted unclaimed-landmark rule (0.73) on each
# (spread_tuned alone: 0.33). The same run is the gn_maddpg cell of
# `python benchmarks/tuning_study.py run n10_local_critic`.
summary: "GN-MADDPG at 10 agents, difference rewards, local-view critics, 150k frames (8-10 min)"
extends: spread_tuned
env:
  num_agents: 10
  task_kwargs: {credit: difference}
control:
  critic_obs: local
  total_frames: 150000
  exploration: {annealing_frames: 90000}
  eval: {every_frames: 15000}
  checkpoint: {every_frames: 150000}
