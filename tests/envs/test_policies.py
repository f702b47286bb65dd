"""Reference policies: random within bounds, Hungarian assignment, greedy beats random."""

import itertools

import pytest
import torch
from tensordict import TensorDict

from marl_gn.envs import (
    SCRIPTED_REFERENCES,
    GreedySpreadPolicy,
    NearestLandmarkPolicy,
    RandomPolicy,
    UnclaimedLandmarkPolicy,
    hungarian_targets,
    make_env,
    mean_episode_return,
    nearest_targets,
    normalized_score,
    steer,
    unclaimed_targets,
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


# Two agents on the x axis, at 0 and 1. Landmarks: a at 0.4 (nearest to both; agent 0 is closer),
# b at 2.0 (nearer to agent 1 than to agent 0), c at -1.0 (nearer to agent 0).
POS = torch.tensor([[0.0, 0.0], [1.0, 0.0]])
A, B, C = [0.4, 0.0], [2.0, 0.0], [-1.0, 0.0]


def _is(targets, *points):
    return torch.equal(targets, torch.tensor(points))


def test_nearest_landmark_targets_the_nearest_whatever_the_teammates():
    assert _is(nearest_targets(POS, torch.tensor([A, B])), A, A)


def test_unclaimed_landmark_leaves_a_claimed_landmark_to_the_closer_teammate():
    # agent 1: a is claimed by agent 0 (0.4 < 0.6), b is free (agent 0 is at 2.0 > 1.0)
    assert _is(unclaimed_targets(POS, torch.tensor([A, B])), A, B)
    # agent 1: a and c are both closer to agent 0: every landmark claimed, its nearest, a
    assert _is(unclaimed_targets(POS, torch.tensor([A, C])), A, A)


@pytest.mark.parametrize("batch", [(), (3,), (2, 3)])
def test_scripted_policies_steer_to_their_targets_on_any_batch(batch):
    node = torch.cat([torch.zeros(2, 2), POS], -1).expand(*batch, 2, 4)
    landmarks = torch.tensor([A, B]).expand(*batch, 2, 2)
    td = TensorDict({("agents", "node_state"): node, "landmark_pos": landmarks}, batch)
    for cls, target in ((NearestLandmarkPolicy, [A, A]), (UnclaimedLandmarkPolicy, [A, B])):
        action = cls("mpe2", 5.0)(td.clone())["agents", "action"]
        want = steer(torch.tensor(target), node, kp=15.0, kd=4.0, max_force=5.0, action_form="mpe2")
        assert action.shape == (*batch, 2, 5) and torch.equal(action, want)
    # agent 1 pushes right to b at 2.0 (UnclaimedLandmarkPolicy), left to a at 0.4 (Nearest...)
    unclaimed = UnclaimedLandmarkPolicy("force", 1.0)(td.clone())["agents", "action"]
    nearest = NearestLandmarkPolicy("force", 1.0)(td.clone())["agents", "action"]
    assert (unclaimed[..., 1, 0] > 0).all() and (nearest[..., 1, 0] < 0).all()


def test_decentralized_references_score_between_random_and_greedy_at_n3():
    torch.manual_seed(0)
    env = make_env("simple_spread", num_agents=3, num_envs=8, seed=0)
    random_ret = mean_episode_return(env, RandomPolicy(env.action_spec))
    greedy_ret = mean_episode_return(env, GreedySpreadPolicy.for_env(env))
    for name, cls in SCRIPTED_REFERENCES.items():
        score = normalized_score(mean_episode_return(env, cls.for_env(env)), random_ret, greedy_ret)
        assert 0.0 < score < 1.0, name
