# GN-MADDPG with the paper's other embedding (sections 4.3 and 5.2): a MADDPG expert is trained
# first (RUN_DIR/expert, the quickstart schedule with control.algorithm=maddpg), the GN module then
# learns to predict the expert's actions from the agents' node states (RUN_DIR/pretrain,
# marl_gn/recipes/predict_action_gn.yaml with predict.policy: checkpoint), and the frozen module is the
# critics' embedding E_i, read by the policy too (the paper). One `marl-gn train` runs the three
# stages in one run folder; --resume continues any of them.
summary: "The paper's pipeline with a MADDPG expert: GN trained on its actions, then frozen in GN-MADDPG"
extends: spread_paper
control:
  embedding:
    mode: frozen
    pretrain:
      recipe: predict_action_gn
      expert: spread_paper
      expert_overrides: [control.algorithm=maddpg]
