# Cooperative Navigation (simple_spread) with 30 agents on the constant-density world (the side
# grows with sqrt(N), env.task_kwargs.constant_density; in mpe2's [-1, 1]^2 world 30 agents are
# crowding, not coordination): spread_n6's settings (GN-MADDPG, difference rewards, critics on the
# local view; docs/results.md, "Do the agents learn at 6, 10 and 30 agents?") with the GN
# embedding on each agent's 4 nearest neighbours, 100k frames (ten evaluations, noise annealed
# over 60k), a replay buffer of 50k transitions, 17-18 minutes on 2 CPU cores: 0.73 [0.72, 0.73] over
# seeds 0-2 (0.73, 0.72, 0.73; the unclaimed-landmark rule 0.69). The gn_maddpg
# cell of `python benchmarks/tuning_study.py run n30_long`. `control.init_from=RUN` starts it from
# a spread_n10 run (every weight fits at any N).
summary: "GN-MADDPG at 30 agents, constant-density world, 4-NN graph, 100k frames (17-18 min)"
extends: spread_tuned
env:
  num_agents: 30
  task_kwargs: {credit: difference, constant_density: true}
control:
  critic_obs: local
  embedding: {graph: knn, k: 4}
  replay: {size: 50000}
  total_frames: 100000
  exploration: {annealing_frames: 60000}
  eval: {every_frames: 10000}
  checkpoint: {every_frames: 100000}
