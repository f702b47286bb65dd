# Cooperative Navigation with 30 agents on the constant-density world as the last step of a
# curriculum over N = 3 -> 6 -> 10 -> 30 in one run folder: spread_n10_curriculum (its own stages
# in RUN_DIR/curriculum/curriculum/...) is trained first, then spread_n30 starts from its learner
# and trains 50k frames (five evaluations, noise annealed over 30k). Every stage ends with its
# 100-episode final evaluation. Results: docs/results.md, "Do the agents learn at 6, 10 and 30
# agents?".
summary: "Curriculum N = 3 -> 6 -> 10 -> 30 in one folder: spread_n10_curriculum, then spread_n30 for 50k frames"
extends: spread_n30
control:
  curriculum: {recipe: spread_n10_curriculum}
  total_frames: 50000
  exploration: {annealing_frames: 30000}
  eval: {every_frames: 10000}
  checkpoint: {every_frames: 50000}
