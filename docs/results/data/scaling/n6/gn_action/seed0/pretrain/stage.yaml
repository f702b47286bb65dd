status: done
metrics:
  predict/action_mse: 0.07987736165523529
  predict/mean_action_mse: 0.0821424201130867
  predict/direction_agreement: 0.4495833218097687
