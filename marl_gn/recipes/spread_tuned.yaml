# Cooperative Navigation (simple_spread) with the settings of the tuning study of docs/results.md
# (issue 22), on the quickstart's schedule (8 environments, 8 updates of 512 transitions per 200
# frames, 260k frames at N = 3): each policy reads the local view (its own state, the 3 nearest
# landmarks and the 2 nearest teammates, nearest first: a fixed size, so one shared policy runs at
# any N) and the critics are TD3's (twin critics, target-policy smoothing, delayed policy
# updates). GN-MADDPG by default; `control.algorithm=maddpg` or `ddpg` for
# the others, `env.num_agents=6` with the schedule of docs/results.md for more agents. The
# paper-faithful recipes (spread_paper, spread_maddpg, ...) keep openai/maddpg's settings.
summary: "The tuned settings (local-view policies, TD3 critics) the N = 3-30 recipes extend, 3 agents, 260k frames"
extends: spread_paper
control:
  policy_obs: local
  td3: {twin_critics: true, target_noise: 0.1, target_noise_clip: 0.25, policy_delay: 2}
