# GN-MADDPG (the paper): each critic sees its own observation and action and the fixed-size GN
# embedding E_i (hidden size 8) of all agents' node states; the policy sees (o_i, E_i).
# Shared parameters, so the policy runs at any N (marl-gn evaluate RUN --num-agents 10).
# The GN module is trained with the critic (embedding.mode: joint); for the paper's pretrained,
# frozen E: control.embedding.mode=frozen control.embedding.checkpoint=PREDICTOR.pt
summary: "GN-MADDPG (the paper) with openai/maddpg's settings, 3 agents, 1.5M frames"
extends: spread_maddpg
control:
  algorithm: gn_maddpg
  share_params: true
  policy_sees_embedding: true
  embedding: {mode: joint, hidden_size: 8, hidden_features: 8, num_steps: 1, aux_weight: 0.0}
