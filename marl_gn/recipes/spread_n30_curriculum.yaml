# Cooperative Navigation with 30 agents on the constant-density world as the last step of a
# curriculum over N = 3 -> 6 -> 10 -> 30 in one run folder: spread_n10_curriculum (its own stages
# in RUN_DIR/curriculum/curriculum/...) is trained first, then spread_n30 starts from its learner
# and trains 50k frames (five evaluations, noise annealed over 30k). Every stage ends with its
# 100-episode final evaluation: 0.68 [0.65, 0.70] over seeds 0-2 at N = 30 (spread_n30 from
# scratch on 100k frames: 0.73), 17-22 minutes a seed on 2 CPU cores. Results: docs/results.md,
# "Do the agents learn at 6, 10 and 30 agents?".
summary: "Curriculum N = 3 -> 6 -> 10 -> 30 in one folder: then spread_n30 for 50k frames (17-22 min)"
extends: spread_n30
control:
  curriculum: {recipe: spread_n10_curriculum}
  total_frames: 50000
  exploration: {annealing_frames: 30000}
  eval: {every_frames: 10000}
  checkpoint: {every_frames: 50000}
