# Next-state prediction with the MLP baseline over all agents (paper Fig. 7, left column).
summary: "Next-state prediction with the MLP baseline over all agents (Fig. 7), 3000 iterations"
extends: predict_state_gn
predict:
  model:
    name: mlp
  window: 1
