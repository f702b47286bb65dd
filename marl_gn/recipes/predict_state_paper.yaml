# The paper's schedule for next-state prediction: 100,000 iterations, batch 200, Adam 1e-3, fresh
# trajectories every 100 iterations, hidden size 8. Hours on a laptop CPU.
summary: "Next-state prediction on the paper's schedule: 100k iterations (hours on a CPU)"
extends: predict_state_gn
predict:
  iterations: 100000
  eval_every: 5000
  checkpoint_every: 5000
