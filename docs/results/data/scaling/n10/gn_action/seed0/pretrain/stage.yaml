status: done
metrics:
  predict/action_mse: 0.08575693517923355
  predict/mean_action_mse: 0.1022680252790451
  predict/direction_agreement: 0.47725000977516174
