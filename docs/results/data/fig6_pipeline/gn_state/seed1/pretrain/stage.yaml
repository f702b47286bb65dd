status: done
metrics:
  predict/one_step_mse: 0.0023461077362298965
  predict/one_step_position_mse_h1: 4.096968098110665e-07
  predict/one_step_position_mse_h5: 2.197848334617447e-05
  predict/one_step_position_mse_h20: 3.405324378036312e-07
  predict/one_step_position_mse_h100: 2.9888661856602994e-07
  predict/given_velocity_position_mse_h1: 4.096968098110665e-07
  predict/given_velocity_position_mse_h5: 0.0014440187951549888
  predict/given_velocity_position_mse_h20: 0.0015758521622046828
  predict/given_velocity_position_mse_h100: 0.0019166921265423298
  predict/recursive_position_mse_h1: 4.096968098110665e-07
  predict/recursive_position_mse_h5: 0.05002201721072197
  predict/recursive_position_mse_h20: 0.1468454748392105
  predict/recursive_position_mse_h100: 0.20568853616714478
