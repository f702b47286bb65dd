"""TensorDict keys added by the modules layer, declared once (beside :mod:`marl_gn.keys`).

Every entry is a per-agent leaf under its group, ``(group, LEAF)``; build the key with
:func:`marl_gn.keys.group_key`::

    (group, "embedding")           float32 [*B, N, H]   GN embedding E_i of each agent
    (group, "gn_hidden")           float32 [*B, N, H]   hidden graph the GN module reads at t
    ("next", group, "gn_hidden")   float32 [*B, N, H]   hidden graph it wrote at t (read at t+1)
    (group, "local_observation")   float32 [*B, N, D]   local observation (policy_obs: local)
    (group, "entity_embedding")    float32 [*B, N, D]   entity encoding of agent i's scene, the
                                                        policy's (policy_obs: entity)
    (group, "entity_observation")  float32 [*B, N, 4+D] [node_state, entity_embedding]
    (group, "critic_entity_embedding")  float32 [*B, N, D]  the critic's own entity encoding
                                                        (critic_obs: entity)
    (group, "actor_param")         float32 [*B, N, act] pre-tanh actor output
    (group, "policy_action")       float32 [*B, N, act] a_i from the current policy, beside the
                                                        replayed actions (actor_update: own)
    (group, "critic_input")        float32 [*B, N, D]   what agent i's critic sees (the view)
    (group, "state_action_value")  float32 [*B, N, 1]   Q_i
    (group, "twin_state_action_value")
                                   float32 [*B, N, 1]   Q2_i, the twin critic (control.td3)
    (group, "td_error")            float32 [*B, N]      squared TD error of Q_i
    (group, "steps_to_next_obs")   int64   [*B, N, 1]   steps k of an n-step transition, whose
                                                        target discounts Q' by gamma^k (n_step)

Example:
    >>> from marl_gn import keys
    >>> from marl_gn.modules.keys import EMBEDDING
    >>> keys.group_key(keys.AGENTS, EMBEDDING)
    ('agents', 'embedding')
"""

EMBEDDING = "embedding"
GN_HIDDEN = "gn_hidden"
LOCAL_OBSERVATION = "local_observation"
ENTITY_EMBEDDING = "entity_embedding"
ENTITY_OBSERVATION = "entity_observation"
CRITIC_ENTITY_EMBEDDING = "critic_entity_embedding"
ACTOR_PARAM = "actor_param"
POLICY_ACTION = "policy_action"
ACTOR_INPUT = "actor_input"
CRITIC_INPUT = "critic_input"
STATE_ACTION_VALUE = "state_action_value"
TWIN_STATE_ACTION_VALUE = "twin_state_action_value"
TD_ERROR = "td_error"
STEPS_TO_NEXT_OBS = "steps_to_next_obs"
