status: done
metrics:
  predict/action_mse: 0.0704941377043724
  predict/mean_action_mse: 0.07801882922649384
  predict/direction_agreement: 0.5325000286102295
