status: done
metrics:
  predict/one_step_mse: 0.0030812514014542103
  predict/one_step_position_mse_h1: 3.3270819699282583e-07
  predict/one_step_position_mse_h5: 7.823600753908977e-06
  predict/one_step_position_mse_h20: 9.516363093098335e-07
  predict/one_step_position_mse_h100: 9.92073978522967e-07
  predict/given_velocity_position_mse_h1: 3.3270819699282583e-07
  predict/given_velocity_position_mse_h5: 0.0004552953178063035
  predict/given_velocity_position_mse_h20: 0.0006505771889351308
  predict/given_velocity_position_mse_h100: 0.007785812020301819
  predict/recursive_position_mse_h1: 3.3270819699282583e-07
  predict/recursive_position_mse_h5: 0.050068315118551254
  predict/recursive_position_mse_h20: 0.14256466925144196
  predict/recursive_position_mse_h100: 0.25242045521736145
