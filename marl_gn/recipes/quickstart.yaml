# Quickstart (`make train`): GN-MADDPG on Cooperative Navigation (simple_spread) with 3 agents:
# the tuned settings of marl_gn/recipes/spread_tuned.yaml (the local view for the policies, TD3's
# critics) with the two changes that made the agents learn at 6 and 10 agents (docs/results.md,
# "Do the agents learn at 6, 10 and 30 agents?"): each agent learns from its difference reward
# (env.task_kwargs.credit; scored on mpe2's shared reward) and each critic reads the agent's local
# view and action and the GN embedding E_i of all agents' node states (control.critic_obs); the
# GN module is trained with the critics. With them the curve is level at about 0.8 from 60k
# frames on, so the schedule is 100k frames (ten evaluations, noise annealed over 60k; about
# 2.5 minutes of training on 2 CPU cores). The n3_quick cell of benchmarks/tuning_study.py; the
# 260k-frame schedule with openai/maddpg's settings is marl_gn/recipes/spread_paper.yaml.
summary: "Start here: GN-MADDPG, 3 agents, the many-agent settings, 100k frames (about 3 min on 2 cores)"
extends: spread_tuned
env:
  task_kwargs: {credit: difference}
control:
  critic_obs: local
  total_frames: 100000
  exploration: {annealing_frames: 60000}
  eval: {every_frames: 10000}
  checkpoint: {every_frames: 100000}
