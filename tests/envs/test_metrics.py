"""Task metrics equal values computed by hand from positions, and agree with mpe2's own data."""

import itertools
import math

import numpy as np
import pytest
import torch

from marl_gn.envs import episode_metrics, make_env, spread_metrics, task_metrics

from .conftest import BACKENDS


def test_spread_metrics_by_hand():
    agents = torch.tensor([[[0.0, 0.0], [0.25, 0.0], [2.0, 2.0]]])
    landmarks = torch.tensor([[[0.0, 0.05], [1.0, 0.0], [2.0, 2.09]]])
    m = spread_metrics(agents, landmarks, torch.full((3,), 0.15))
    assert m["collisions"].item() == 1  # agents 0 and 1: 0.25 < 0.3
    assert m["landmarks_covered"].item() == 2  # landmarks 0 and 2
    assert m["min_dist_sum"].item() == pytest.approx(0.05 + 0.75 + 0.09, abs=1e-6)


def _by_hand(task, pos, lm, goal, size, adv):
    """Plain-Python version of the metric definitions in docs/envs.md."""
    d = math.dist
    agents = range(len(pos))
    if task == "simple_spread":
        near = [min(d(a, x) for a in pos) for x in lm]
        return {
            "collisions": sum(
                d(pos[i], pos[j]) < size[i] + size[j] for i, j in itertools.combinations(agents, 2)
            ),
            "min_dist_sum": sum(near),
            "landmarks_covered": sum(x < 0.1 for x in near),
        }
    if task == "simple_tag":
        return {
            "catches": sum(
                d(pos[i], pos[j]) < size[i] + size[j]
                for i in agents
                for j in agents
                if adv[i] and not adv[j]
            )
        }
    g = lm[goal]
    if task == "simple_speaker_listener":
        return {"goal_dist": d(pos[1], g)}
    good = "good_goal_dist" if task == "simple_adversary" else "agent_goal_dist"
    return {
        good: min(d(pos[i], g) for i in agents if not adv[i]),
        "adversary_goal_dist": min(d(pos[i], g) for i in agents if adv[i]),
    }


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    "task",
    ["simple_spread", "simple_tag", "simple_adversary", "simple_push", "simple_speaker_listener"],
)
def test_env_metrics_match_hand_computation(task, backend):
    env = make_env(task, backend=backend, num_envs=3, seed=4)
    td = env.rollout(8)["next"]
    pos = torch.cat([td[g, "node_state"][..., 2:] for g in env.groups], dim=-2)
    size = env._agent_size.tolist()
    adv = env._adversary.tolist()
    if backend == "pettingzoo":
        goal = env._goal.tolist()
    elif backend == "torch":
        goal = env.world.goal.tolist()
    else:
        goal = [env._goal_index()[0].item()] * 3
    for b, t in itertools.product(range(3), range(8)):
        p = pos[b, t].double().tolist()
        lm = td["landmark_pos"][b, t].double().tolist()
        expected = _by_hand(task, p, lm, goal[b], size, adv)
        for name, value in expected.items():
            assert td["metrics", name][b, t].item() == pytest.approx(value, abs=1e-5), name


def test_spread_metrics_agree_with_mpe2_benchmark_data():
    env = make_env("simple_spread", num_agents=4, num_envs=2, seed=0)
    td = env.rollout(6)
    for b, raw in enumerate(env.sim_envs):
        data = [raw.scenario.benchmark_data(a, raw.world) for a in raw.world.agents]
        _, _, min_dists, occupied = data[0]
        pair_collisions = sum(x[1] for x in data) / 2  # mpe2 counts each pair from both ends
        m = td["next", "metrics"][b, -1]
        assert m["min_dist_sum"].item() == pytest.approx(min_dists, abs=1e-5)
        assert m["landmarks_covered"].item() == occupied
        assert m["collisions"].item() == pair_collisions


def test_episode_metrics_sum_counts_and_average_distances():
    env = make_env("simple_spread", num_envs=2, seed=0)
    td = env.rollout(25)
    ep = episode_metrics(td)
    step = td["next", "metrics"]
    torch.testing.assert_close(ep["collisions"], step["collisions"].sum(-1))
    torch.testing.assert_close(ep["min_dist_sum"], step["min_dist_sum"].mean(-1))
    torch.testing.assert_close(ep["landmarks_covered_final"], step["landmarks_covered"][:, -1])


def test_task_metrics_batch_shapes():
    out = task_metrics(
        "simple_push",
        torch.zeros(5, 2, 2, 2),
        torch.ones(5, 2, 2, 2),
        torch.zeros(5, 2, dtype=torch.long),
        torch.ones(2),
        torch.tensor([True, False]),
    )
    assert out["agent_goal_dist"].shape == (5, 2)
    np.testing.assert_allclose(out["adversary_goal_dist"].numpy(), math.sqrt(2), rtol=1e-6)
