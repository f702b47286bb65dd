# DDPG with independent learners on Cooperative Navigation: each critic sees only its own
# observation and action. Same settings as spread_maddpg; N by override: env.num_agents=10.
summary: "Independent DDPG learners with openai/maddpg's settings, 3 agents, 1.5M frames"
extends: spread_maddpg
control:
  algorithm: ddpg
