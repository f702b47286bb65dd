# GN-MADDPG with the paper's pipeline (sections 4 and 5.2): the GN module is first trained on
# next-state prediction from every agent's [node state, action] (marl_gn/recipes/predict_state_gn.yaml,
# random-policy data), then it is the critics' embedding, frozen. E_t then depends on every
# agent's action at t: in the actor loss agent i's own action comes from its policy and the
# others' from the replay buffer (control.actor_update: own, openai/maddpg). The policy reads
# (o_i, h_i^{t-1}): E_t needs its own action. One `marl-gn train` runs both stages in one run
# folder (RUN_DIR/pretrain, then RUN_DIR); --resume continues either. The control schedule is the
# quickstart's.
summary: "The paper's pipeline: GN trained on next-state prediction, then frozen in GN-MADDPG's critics"
extends: spread_paper
control:
  embedding:
    mode: frozen
    pretrain:
      recipe: predict_state_gn
