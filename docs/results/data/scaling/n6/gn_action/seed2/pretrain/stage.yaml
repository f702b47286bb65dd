status: done
metrics:
  predict/action_mse: 0.09820625931024551
  predict/mean_action_mse: 0.09730593860149384
  predict/direction_agreement: 0.34187498688697815
