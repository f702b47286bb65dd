status: done
metrics:
  predict/action_mse: 0.09435929358005524
  predict/mean_action_mse: 0.09946976602077484
  predict/direction_agreement: 0.4879166781902313
