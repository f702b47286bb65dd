status: done
metrics:
  predict/one_step_mse: 0.002696990268304944
  predict/one_step_position_mse_h1: 3.114200239906495e-07
  predict/one_step_position_mse_h5: 3.1348245101980865e-05
  predict/one_step_position_mse_h20: 3.2401751468569273e-06
  predict/one_step_position_mse_h100: 5.394981030804047e-07
  predict/given_velocity_position_mse_h1: 3.114200239906495e-07
  predict/given_velocity_position_mse_h5: 0.003432168625295162
  predict/given_velocity_position_mse_h20: 0.0038963009137660265
  predict/given_velocity_position_mse_h100: 0.006657283753156662
  predict/recursive_position_mse_h1: 3.114200239906495e-07
  predict/recursive_position_mse_h5: 0.04912625625729561
  predict/recursive_position_mse_h20: 0.1336367428302765
  predict/recursive_position_mse_h100: 0.2225961685180664
