# Cooperative Navigation with 10 agents as the third step of a curriculum over N:
# spread_n6_curriculum (N = 3, then 6) is trained first in RUN_DIR/curriculum, then spread_n10
# starts from its learner and trains 75k frames (five evaluations, noise annealed over 45k).
# Results: docs/results.md, "Do the agents learn at 6, 10 and 30 agents?".
summary: "Curriculum N = 3 -> 6 -> 10 in one folder: then spread_n10 for 75k frames (7-11 min)"
extends: spread_n10
control:
  curriculum: {recipe: spread_n6_curriculum}
  total_frames: 75000
  exploration: {annealing_frames: 45000}
  eval: {every_frames: 15000}
  checkpoint: {every_frames: 75000}
