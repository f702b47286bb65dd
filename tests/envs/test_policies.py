"""Reference policies: random within bounds, Hungarian assignment, greedy beats random."""

import itertools

import pytest
import torch
from tensordict import TensorDict

from marl_gn.envs import (
    GreedySpreadPolicy,
    RandomPolicy,
    hungarian_targets,
    make_env,
    mean_episode_return,
    normalized_score,
)

from .conftest import BACKENDS


@pytest.mark.parametrize("batch", [(), (7,), (2, 3)])
def test_random_policy_respects_bounds_on_any_batch(batch):
    env = make_env("simple_speaker_listener")
    td = RandomPolicy(env.action_spec)(TensorDict({}, batch_size=batch))
    for g in env.groups:
        spec = env.action_spec[g, "action"]
        a = td[g, "action"]
        assert a.shape == (*batch, *spec.shape[1:])
        assert (a >= spec.space.low[0]).all() and (a <= spec.space.high[0]).all()


def test_hungarian_matches_brute_force():
    torch.manual_seed(0)
    pos, lm = torch.rand(6, 4, 2), torch.rand(6, 4, 2)
    target = hungarian_targets(pos, lm)
    for b in range(6):
        best = min(
            itertools.permutations(range(4)),
            key=lambda p, b=b: sum((pos[b, i] - lm[b, j]).norm() for i, j in enumerate(p)),
        )
        torch.testing.assert_close(target[b], lm[b, list(best)])


@pytest.mark.parametrize("backend", BACKENDS)
def test_greedy_beats_random_by_a_wide_margin(backend):
    torch.manual_seed(0)
    env = make_env("simple_spread", num_agents=3, backend=backend, num_envs=16, seed=0)
    random_ret = mean_episode_return(env, RandomPolicy(env.action_spec))
    greedy = GreedySpreadPolicy.for_env(env)
    td = env.rollout(25, greedy)
    spec = env.action_spec["agents", "action"]
    assert (td["agents", "action"] >= spec.space.low[0]).all()
    assert (td["agents", "action"] <= spec.space.high[0]).all()
    greedy_ret = mean_episode_return(env, greedy)
    assert greedy_ret - random_ret > 0.3 * abs(random_ret)
    # the expert covers landmarks: final distance sum well below random's
    assert td["next", "metrics", "min_dist_sum"][:, -1].mean() < 0.5


def test_greedy_rejects_other_tasks_and_forms():
    with pytest.raises(ValueError, match="task"):
        GreedySpreadPolicy.for_env(make_env("simple_tag"))
    with pytest.raises(ValueError, match="action_form"):
        GreedySpreadPolicy("discrete", 1.0)


def test_normalized_score():
    assert normalized_score(-30.0, -30.0, -10.0) == 0.0
    assert normalized_score(-10.0, -30.0, -10.0) == 1.0
