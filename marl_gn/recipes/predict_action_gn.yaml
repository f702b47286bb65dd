# Expert-action prediction with the GN module (paper sections 4.3, 5.2): predict the scripted greedy
# expert's action from the agents' node states [vx, vy, x, y]. predict.inputs=observation gives
# the model each agent's whole observation, landmarks included.
summary: "Expert-action prediction with the GN from node states (sections 4.3, 5.2), 3000 iterations"
env:
  num_agents: 3
  max_steps: 25
predict:
  target: action
  inputs: node_state
  policy: greedy
  model:
    name: gn
    hidden_size: 8
  iterations: 3000
  batch_size: 200
  window: 5
  lr: 0.001
  refresh_every: 100
  episodes_per_refresh: 16
  eval_episodes: 32
  horizon: 25
  eval_every: 1000
  checkpoint_every: 1000
