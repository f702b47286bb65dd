# Cooperative Navigation with 6 agents as the second step of a curriculum over N (EPC, Long et
# al. 2020): the quickstart (N = 3, 100k frames) is trained first in RUN_DIR/curriculum, then
# spread_n6 starts from its learner (control.curriculum: every weight of the quickstart's
# GN-MADDPG fits at N = 6, its inputs do not grow with N) and trains 50k frames (five
# evaluations, noise annealed over 30k). One `marl-gn train` runs both stages; --resume continues
# either. Results: docs/results.md, "Do the agents learn at 6, 10 and 30 agents?".
summary: "Curriculum N = 3 -> 6 in one folder: the quickstart, then spread_n6 for 50k frames (4-5 min)"
extends: spread_n6
control:
  curriculum: {recipe: quickstart}
  total_frames: 50000
  exploration: {annealing_frames: 30000}
  eval: {every_frames: 10000}
  checkpoint: {every_frames: 50000}
