# MATD3 (Ackermann et al. 2019) on Cooperative Navigation: MADDPG's critics with TD3's twin
# critics, target policy smoothing and delayed policy updates (Fujimoto et al. 2018), the noise
# scaled to mpe2's action box [0, 1] (TD3's 0.2 and 0.5 on [-1, 1]). Otherwise spread_maddpg.
summary: "MATD3: MADDPG's critics with TD3's three changes, openai/maddpg's settings, 3 agents, 1.5M frames"
extends: spread_maddpg
control:
  td3: {twin_critics: true, target_noise: 0.1, target_noise_clip: 0.25, policy_delay: 2}
