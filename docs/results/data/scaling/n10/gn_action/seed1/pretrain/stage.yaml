status: done
metrics:
  predict/action_mse: 0.09752609580755234
  predict/mean_action_mse: 0.11024655401706696
  predict/direction_agreement: 0.48124998807907104
