"""TensorDict key names shared by every marl_gn layer, declared once.

Plain constants with no dependencies: ``marl_gn.envs`` writes these keys and the modules layer reads
them. A per-agent entry lives under its group, ``(group, LEAF)``; use :func:`group_key` to build it.

Layout written by :func:`marl_gn.envs.make_env` (``*B`` is the env batch ``[num_envs]``, ``N`` the
number of agents in the group)::

    (group, "observation")     float32 [*B, N, obs]
    (group, "action")          float32 [*B, N, act]     bounds of the simulator
    (group, "node_state")      float32 [*B, N, 4]       [vx, vy, x, y] from the simulator
    (group, "reward")          float32 [*B, N, 1]
    (group, "episode_reward")  float32 [*B, N, 1]
    (group, "done" | "terminated" | "truncated")  bool [*B, N, 1]
    "done" | "terminated" | "truncated"           bool [*B, 1]
    "landmark_pos"             float32 [*B, L, 2]
    ("metrics", name)          float32 [*B]             task metrics of the step (docs/envs.md)

Example:
    >>> from marl_gn import keys
    >>> keys.group_key(keys.AGENTS, keys.NODE_STATE)
    ('agents', 'node_state')
"""

# Groups. simple_spread has one group; tasks with roles have one group per role.
AGENTS = "agents"
ADVERSARIES = "adversaries"
SPEAKER = "speaker"
LISTENER = "listener"

# Per-agent leaves, found under a group.
OBSERVATION = "observation"
ACTION = "action"
REWARD = "reward"
EPISODE_REWARD = "episode_reward"
NODE_STATE = "node_state"
DONE = "done"
TERMINATED = "terminated"
TRUNCATED = "truncated"
RESET = "_reset"

# Root entries.
LANDMARK_POS = "landmark_pos"
METRICS = "metrics"
NEXT = "next"

# node_state columns: velocity first, then position (paper section 5.2).
NODE_STATE_FIELDS = ("vx", "vy", "x", "y")
NODE_STATE_DIM = len(NODE_STATE_FIELDS)
VEL_SLICE = slice(0, 2)
POS_SLICE = slice(2, 4)

DONE_LEAVES = (DONE, TERMINATED, TRUNCATED)


def group_key(group: str, leaf: str) -> tuple[str, str]:
    """Nested key of a per-agent entry.

    Args:
        group (str): Group name, e.g. :data:`AGENTS`.
        leaf (str): Leaf name, e.g. :data:`OBSERVATION`.

    Returns:
        tuple[str, str]: ``(group, leaf)``.
    """
    return (group, leaf)


def metric_key(name: str) -> tuple[str, str]:
    """Nested key of a task metric, ``("metrics", name)``.

    Args:
        name (str): Metric name, e.g. ``"collisions"``.

    Returns:
        tuple[str, str]: ``("metrics", name)``.
    """
    return (METRICS, name)
