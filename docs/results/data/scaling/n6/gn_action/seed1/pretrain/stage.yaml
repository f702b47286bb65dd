status: done
metrics:
  predict/action_mse: 0.11530866473913193
  predict/mean_action_mse: 0.1132936030626297
  predict/direction_agreement: 0.3812499940395355
