# Quickstart: Cooperative Navigation (simple_spread) with 3 agents, a few minutes on a laptop CPU.
extends: base
env:
  num_agents: 3
