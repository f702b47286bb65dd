# Cooperative Navigation (simple_spread) with 6 agents: GN-MADDPG with the tuned settings of
# spread_tuned, each agent learning from its difference reward (env.task_kwargs.credit) and each
# critic reading the agent's local view instead of o_i (control.critic_obs): the two changes the
# diagnosis of docs/results.md chose ("Do the agents learn at 6, 10 and 30 agents?"). The N = 6
# schedule: 100k frames, ten evaluations, noise annealed over 60k, 4-5 minutes on 2 CPU cores,
# then the 100-episode final evaluation: 0.77 [0.75, 0.79] over seeds 0-2, above the scripted
# unclaimed-landmark rule (0.72) on each (spread_tuned alone: 0.38). The same run is the gn_maddpg
# cell of `python benchmarks/tuning_study.py run n6_local_critic`.
summary: "GN-MADDPG at 6 agents, difference rewards, local-view critics, 100k frames (4-5 min)"
extends: spread_tuned
env:
  num_agents: 6
  task_kwargs: {credit: difference}
control:
  critic_obs: local
  total_frames: 100000
  exploration: {annealing_frames: 60000}
  eval: {every_frames: 10000}
  checkpoint: {every_frames: 100000}
