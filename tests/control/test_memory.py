"""The memory estimate made before anything is built: the sizes it computes against the built
environments and networks, and the one-line refusal of what cannot fit, with nothing built."""

import importlib.util

import pytest

from marl_gn import keys
from marl_gn.config import load_recipe
from marl_gn.config.algorithms import algorithm_spec
from marl_gn.control import builders, memory
from marl_gn.control.algorithm import build_algorithm
from marl_gn.control.builders import build_env
from marl_gn.control.memory import (
    EVAL_CHUNK,
    EnvSizes,
    check_evaluation_memory,
    check_memory,
    env_sizes,
    graph_bytes,
    network_bytes,
    training_parts,
    transition_bytes,
    update_bytes,
)
from marl_gn.errors import ResourceError
from marl_gn.modules import EntityEncoder
from marl_gn.modules import keys as mkeys

ENTITY = ["control.policy_obs=entity", "control.critic_obs=entity", "control.entity.size=8"]
LOCAL = ["control.policy_obs=local", "control.critic_obs=local"]
BACKENDS = ["torch", "pettingzoo"] + (["vmas"] if importlib.util.find_spec("vmas") else [])
SIZES = [
    ("simple_spread", 1),
    ("simple_spread", 2),
    ("simple_spread", 4),
    ("simple_tag", 1),
    ("simple_tag", 4),
    ("simple_adversary", 1),
    ("simple_adversary", 3),
    ("simple_speaker_listener", None),
    ("simple_push", None),
]
GIB = 2**30


def _recipe(task, n, backend, *overrides):
    size = f"env.num_agents={'null' if n is None else n}"
    return load_recipe(
        "spread_maddpg",
        [f"env.task={task}", size, f"env.backend={backend}", "env.num_envs=1", *overrides],
    )


def _stored_row(cfg, env) -> int:
    """What the replay buffer stores of one transition, measured on the built environment."""
    row = env.fake_tensordict()[0]
    skip = (keys.EPISODE_REWARD, keys.METRICS)
    size = sum(
        v.numel() * v.element_size()
        for k, v in row.items(True, True)
        if not any(part in skip for part in (k if isinstance(k, tuple) else (k,)))
    )
    agents = sum(len(idx) for idx in env.base_env.group_map.values())
    if algorithm_spec(cfg.control.algorithm).hidden_state:
        size += 2 * agents * cfg.control.embedding.hidden_size * 4
    if cfg.control.n_step > 1:
        size += agents * 8
    algo = build_algorithm(cfg, env)  # the local views it stores (MultiAgentDDPG.store_views)
    views = algo.store_views(env.fake_tensordict())[0]
    size += sum(views.get(k).numel() * views.get(k).element_size() for k in algo.view_keys())
    return size + 8


def _no_memory(monkeypatch, gib=16):
    monkeypatch.setattr(memory, "available_memory", lambda device: gib * GIB)


def test_every_task_has_its_sizes_tested():
    from marl_gn.envs import TASKS

    assert {task for task, _ in SIZES} == set(TASKS)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(("task", "n"), SIZES)
def test_the_sizes_from_the_task_are_those_of_the_built_environment(task, n, backend):
    cfg = _recipe(task, n, backend)
    assert env_sizes(cfg) == EnvSizes.of_env(build_env(cfg))


@pytest.mark.parametrize(
    ("task", "backend", "kwargs"),
    [
        ("simple_spread", "pettingzoo", "{num_agent_neighbors: 2, num_landmark_neighbors: 3}"),
        ("simple_tag", "torch", "{num_good: 2, num_obstacles: 3}"),
        ("simple_tag", "pettingzoo", "{num_good: 3, num_obstacles: 0}"),
    ]
    + (
        [("simple_tag", "vmas", "{num_good_agents: 2, num_landmarks: 1}")]
        if "vmas" in BACKENDS
        else []
    ),
)
def test_the_task_arguments_that_change_the_sizes_are_counted(task, backend, kwargs):
    cfg = _recipe(task, 5, backend, f"env.task_kwargs={kwargs}")
    assert env_sizes(cfg) == EnvSizes.of_env(build_env(cfg))


def test_simple_spread_observes_4_plus_2l_plus_4_n_minus_1_numbers_at_any_n(monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("an environment was built")

    monkeypatch.setattr(builders, "make_env", never)
    for n in (3, 100, 100_000):
        cfg = load_recipe("quickstart", [f"env.num_agents={n}"])
        assert env_sizes(cfg).groups["agents"] == (n, 4 + 2 * n + 4 * (n - 1), 5)
    cfg = load_recipe("quickstart", ["env.num_agents=100000", "env.backend=vmas"])
    assert env_sizes(cfg).groups["agents"] == (100_000, 4 + 2 * 100_000 + 2 * 99_999, 2)


@pytest.mark.parametrize(
    "overrides",
    [[], ["control.exploration.kind=ou"], ["control.model.horizon=2"], ["control.n_step=3"]],
)
@pytest.mark.parametrize(("task", "n"), [("simple_spread", 3), ("simple_tag", 2)])
def test_a_stored_transition_is_counted_to_the_byte(task, n, overrides):
    for cfg in (_recipe(task, n, "torch", *overrides), load_recipe("quickstart", overrides)):
        env = build_env(cfg, init_tracker=cfg.control.exploration.kind == "ou")  # as training
        assert transition_bytes(cfg, env_sizes(cfg)) == _stored_row(cfg, env)


@pytest.mark.parametrize(
    ("algorithm", "inputs"),
    [
        ("ddpg", []),
        ("maddpg", []),
        ("gn_maddpg", []),
        ("maddpg", ENTITY),
        ("gn_maddpg", ENTITY),
        ("gn_maddpg", LOCAL),
    ],
)
def test_estimates_match_the_built_networks_and_critic_inputs(algorithm, inputs, built):
    cfg, algo, batch = built(algorithm, "env.num_agents=4", "control.share_params=false", *inputs)
    weights = sum(p.numel() for g in algo.groups for p in algo.actor_parameters(g))
    weights += sum(p.numel() for g in algo.groups for p in algo.critic_parameters(g))
    # the GN module's weights (a few hundred) are in neither, and left out of the estimate
    critics = [loss.value_network for loss in algo.losses.values()]
    encoders = {m for n in (algo, *critics) for m in n.modules() if isinstance(m, EntityEncoder)}
    assert len(encoders) == (2 if inputs == ENTITY else 0)
    weights -= sum(p.numel() for m in encoders for p in m.parameters())  # left out as well
    env = build_env(cfg)
    assert network_bytes(cfg, env) == pytest.approx(5 * 4 * weights, rel=0.1)
    assert network_bytes(cfg, env_sizes(cfg)) == network_bytes(cfg, env)  # nothing built
    # the critic input of the sampled rows, as the critic builds it
    (group,) = algo.groups
    out = algo.losses[group].value_network(batch[: cfg.control.batch_size].clone())
    rows = out.get((group, mkeys.CRITIC_INPUT)).numel()
    assert update_bytes(cfg, env) == 3 * 4 * rows


def test_maddpg_grows_with_n_squared_and_a_batch_that_does_not_fit_is_refused(tiny, monkeypatch):
    sizes = {}
    for n in (3, 30):
        cfg = tiny("control.algorithm=maddpg", f"env.num_agents={n}")
        sizes[n] = update_bytes(cfg, env_sizes(cfg))
    assert sizes[30] / sizes[3] > 100  # N^2 rows of a joint input that grows with N
    cfg = tiny("control.algorithm=maddpg", "env.num_agents=30", "control.batch_size=1000")
    env = build_env(cfg)
    monkeypatch.setattr(memory, "available_memory", lambda device: None)  # no check
    need = check_memory(cfg, env)
    assert need == check_memory(cfg) > update_bytes(cfg, env) > 0  # the same without env
    monkeypatch.setattr(memory, "available_memory", lambda device: need - 1)
    with pytest.raises(ResourceError) as err:
        check_memory(cfg, env)
    message = str(err.value)
    assert message.startswith("control.batch_size: training needs about")
    assert "one update's critic inputs" in message and "available" in message


def test_the_full_graph_counts_n_n_minus_1_edges_for_every_graph_of_an_update(tiny):
    cfg = tiny("control.algorithm=gn_maddpg", "env.num_agents=10")
    full = graph_bytes(cfg, env_sizes(cfg), 1)
    knn = tiny("control.algorithm=gn_maddpg", "env.num_agents=10", "control.embedding.graph=knn")
    assert full > 0 and graph_bytes(cfg, env_sizes(cfg), 7) == 7 * full
    assert graph_bytes(cfg, env_sizes(cfg), 1, steps=3) == 3 * full
    at = {n: graph_bytes(cfg, env_sizes(cfg, n), 1) for n in (10, 20)}
    assert at[20] / at[10] == (20 * 19) / (10 * 9)
    # k = 4 neighbours: 4 N edges (with their indices, int64) instead of N (N - 1)
    assert graph_bytes(knn, env_sizes(knn), 1) == 10 * 4 * (full // (10 * 9) + 2 * 8)
    assert graph_bytes(tiny("control.algorithm=maddpg"), env_sizes(cfg), 1) == 0

    def edges(*overrides):
        cfg = tiny("control.algorithm=gn_maddpg", "env.num_agents=10", *overrides)
        return {p.what: p.bytes for p in training_parts(cfg)}["one update's GN graph edges"]

    b = cfg.control.batch_size
    assert edges() == 2 * b * full  # the sampled states and their next states
    # on actions, the actor loss runs N copies of every sampled graph
    on_actions = edges("control.embedding.inputs=node_state_action")
    assert on_actions > 2 * b * full * 5


def test_an_evaluation_holds_at_most_one_chunk_whatever_its_episodes(monkeypatch, tiny):
    monkeypatch.setattr(memory, "available_memory", lambda device: None)
    cfg = tiny()
    assert check_evaluation_memory(cfg, episodes=10**12) == check_evaluation_memory(
        cfg, episodes=EVAL_CHUNK
    )
    assert check_evaluation_memory(cfg, episodes=10) < check_evaluation_memory(cfg, episodes=20)


@pytest.mark.parametrize(
    ("overrides", "first", "parts"),
    [
        (
            ["env.num_agents=100000"],
            "control.replay.size: training needs about",
            ["the environments", "one update's GN graph edges", "100000 agents"],
        ),
        (["control.replay.size=1000000000000"], "control.replay.size:", ["the replay buffer"]),
        (
            ["control.replay.size=1000", "control.eval.final_episodes=1000", "env.num_agents=300"],
            "control.eval.final_episodes: training needs about",
            ["the evaluation", "1000 episodes at a time"],
        ),
    ],
)
def test_a_run_that_cannot_fit_is_refused_in_one_line_before_anything_is_built(
    overrides, first, parts, monkeypatch
):
    def never(*args, **kwargs):
        raise AssertionError("an environment was built")

    monkeypatch.setattr(builders, "make_env", never)
    _no_memory(monkeypatch)
    cfg = load_recipe("quickstart", overrides)
    with pytest.raises(ResourceError) as err:
        check_memory(cfg)
    message = str(err.value)
    assert "\n" not in message and message.startswith(first)
    assert "training needs about" in message and "and cpu has 16.0 GiB available; lower" in message
    assert all(part in message for part in parts), message
    lower = message.split("; lower ")[-1]
    assert "env.num_agents" in lower or "control.replay.size" in lower


def test_the_quickstart_and_its_tiny_runs_fit(tiny):
    for cfg in (
        load_recipe("quickstart"),
        tiny(),
        load_recipe("quickstart", ["env.num_agents=10"]),
    ):
        assert check_memory(cfg) < 2 * GIB


@pytest.mark.skipif(__import__("torch").cuda.is_available(), reason="a CUDA device is there")
def test_a_cuda_device_that_is_not_there_is_left_to_the_device_check():
    from marl_gn.control.memory import available_memory

    assert available_memory("cuda") is None and available_memory("cuda:1") is None
    assert available_memory("cpu") > 0
    check_memory(load_recipe("quickstart", ["device=cuda"]))  # no estimate refused, no error
