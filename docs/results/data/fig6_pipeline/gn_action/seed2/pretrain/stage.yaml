status: done
metrics:
  predict/action_mse: 0.09842675924301147
  predict/mean_action_mse: 0.09851525723934174
  predict/direction_agreement: 0.4208333194255829
