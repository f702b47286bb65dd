# MADDPG on simple_push (MADDPG paper, and this paper's Fig. 4): one set of actors and critics per
# group, every critic sees the observations and actions of all groups. openai/maddpg settings.
summary: "MADDPG on simple_push (paper Fig. 4), openai/maddpg's settings, 1.5M frames"
extends: spread_maddpg
env:
  task: simple_push
  num_agents: null
