status: done
metrics:
  predict/action_mse: 0.10209839791059494
  predict/mean_action_mse: 0.11354067176580429
  predict/direction_agreement: 0.48387500643730164
