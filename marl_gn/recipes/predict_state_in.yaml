# Next-state prediction with an Interaction Network (paper section 5.3, Fig. 7, right column).
summary: "Next-state prediction with an Interaction Network (Fig. 7), 3000 iterations"
extends: predict_state_gn
predict:
  model:
    name: in
  window: 1               # not recurrent: single steps
