# DDPG with independent learners on Cooperative Navigation: each critic sees only its own
# observation and action. Same settings as maddpg_spread; N by override: env.num_agents=10.
extends: maddpg_spread
control:
  algorithm: ddpg
