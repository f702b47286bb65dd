# Cooperative Navigation with spread_tuned's settings and MADDPG's critics, whose TD targets are
# expanded by 3 imagined steps of a GN dynamics model trained online on the replay buffer
# (model-based value expansion, issue 23: docs/control.md, "A world model in the critics'
# targets"; measured against the model-free runs in docs/results.md). control.model.kind=simulator
# gives the exact model instead (the upper bound), mlp or in the baselines; horizon 0 is the
# model-free target.
summary: "MADDPG with value expansion by 3 steps of a GN world model trained online, 3 agents, 260k frames"
extends: spread_tuned
control:
  algorithm: maddpg
  model: {kind: gn, horizon: 3, warmup_updates: 1000}
