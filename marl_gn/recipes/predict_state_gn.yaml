# Next-state prediction with the recurrent GN module of Fig. 2 (paper sections 4.1, 4.2, 5.2).
# Cooperative Navigation, random policy; 10 agents with env.num_agents=10.
# A fast schedule; marl_gn/recipes/predict_state_paper.yaml has the paper's 100k iterations.
summary: "Next-state prediction with the recurrent GN of Fig. 2, random policy, 3000 iterations"
env:
  num_agents: 3
  max_steps: 100          # episodes as long as the 100-step rollouts
predict:
  target: state
  policy: random
  model:
    name: gn
    hidden_size: 8        # paper: 8
    message_passing_steps: 1
  iterations: 3000
  batch_size: 200         # paper: 200
  window: 10              # steps the hidden graph is carried through in training
  lr: 0.001               # paper: 0.001
  refresh_every: 100      # paper: new trajectories every 100 iterations
  episodes_per_refresh: 8
  eval_episodes: 32
  horizon: 100
  eval_every: 1000
  checkpoint_every: 1000
