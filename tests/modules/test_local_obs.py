"""The local observation holds the positions o_i holds, at a size that does not depend on N."""

import pytest
import torch
from tensordict import TensorDict

from marl_gn import keys
from marl_gn.envs import make_env
from marl_gn.modules import LocalObservation, local_observation, local_observation_size
from marl_gn.modules import keys as mkeys

G = keys.AGENTS
LOCAL = (G, mkeys.LOCAL_OBSERVATION)


def _slots(x, start, count):
    """``count`` (dx, dy, present) slots of ``x`` from ``start`` as ``[..., count, 3]``."""
    return x[..., start : start + 3 * count].unflatten(-1, (count, 3))


def _sorted_by_distance(rel):
    order = rel.norm(dim=-1).argsort(dim=-1)
    return rel.gather(-2, order.unsqueeze(-1).expand_as(rel))


@pytest.mark.parametrize("n", [2, 3, 5])
def test_full_local_observation_holds_the_positions_of_mpe_o_i(n):
    env = make_env("simple_spread", num_agents=n, num_envs=3, seed=0)
    td = env.rollout(4, break_when_any_done=False)
    obs = td[G, keys.OBSERVATION]  # [E, T, N, 4 + 2N + 2(N-1) + 2(N-1)]
    module = LocalObservation(G, landmarks=n, agents=n - 1)
    local = module(td.clone())[LOCAL]
    assert local.shape[-1] == module.size == local_observation_size(n, n - 1)
    torch.testing.assert_close(local[..., :4], obs[..., :4])  # own velocity and position
    land = _slots(local, 4, n)
    mates = _slots(local, 4 + 3 * n, n - 1)
    assert (land[..., 2] == 1).all() and (mates[..., 2] == 1).all()
    o_land = obs[..., 4 : 4 + 2 * n].unflatten(-1, (n, 2))
    o_mates = obs[..., 4 + 2 * n : 4 + 2 * n + 2 * (n - 1)].unflatten(-1, (n - 1, 2))
    # the same relative positions, nearest first instead of by index
    torch.testing.assert_close(land[..., :2], _sorted_by_distance(o_land), atol=1e-5, rtol=0)
    torch.testing.assert_close(mates[..., :2], _sorted_by_distance(o_mates), atol=1e-5, rtol=0)


def test_size_is_fixed_and_missing_slots_are_flagged():
    state = torch.randn(7, 2, 4)  # 2 agents
    landmarks = torch.randn(7, 1, 2)  # 1 landmark
    out = local_observation(state, landmarks, landmarks=3, agents=2)
    assert out.shape == (7, 2, local_observation_size(3, 2))
    land, mates = _slots(out, 4, 3), _slots(out, 13, 2)
    assert land[..., 0, 2].eq(1).all() and land[..., 1:, :].eq(0).all()
    assert mates[..., 0, 2].eq(1).all() and mates[..., 1:, :].eq(0).all()
    # the one teammate is the other agent
    torch.testing.assert_close(mates[:, 0, 0, :2], state[:, 1, 2:] - state[:, 0, 2:])
    for n in (3, 10, 30):
        many = local_observation(torch.randn(1, n, 4), torch.randn(1, n, 2), landmarks=3, agents=2)
        assert many.shape == (1, n, out.shape[-1])


def test_permuting_agents_permutes_the_local_observation():
    torch.manual_seed(0)
    state, landmarks = torch.randn(5, 6, 4), torch.randn(5, 6, 2)
    perm = torch.randperm(6)
    a = local_observation(state, landmarks, landmarks=3, agents=2)
    b = local_observation(state[:, perm], landmarks[:, torch.randperm(6)], landmarks=3, agents=2)
    torch.testing.assert_close(b, a[:, perm])


def test_nearest_first():
    state = torch.zeros(1, 1, 4)
    landmarks = torch.tensor([[[3.0, 0.0], [0.0, -1.0], [2.0, 0.0]]])
    out = local_observation(state, landmarks, landmarks=2, agents=0)
    assert out[0, 0, 4:].tolist() == [0.0, -1.0, 1.0, 2.0, 0.0, 1.0]


def test_module_reads_and_writes_the_declared_keys():
    module = LocalObservation(G, landmarks=1, agents=1)
    td = TensorDict(
        {(G, keys.NODE_STATE): torch.randn(2, 3, 3, 4), keys.LANDMARK_POS: torch.randn(2, 3, 3, 2)},
        [2, 3],
    )
    assert module.in_keys == [(G, keys.NODE_STATE), keys.LANDMARK_POS]
    assert module(td)[LOCAL].shape == (2, 3, 3, 10)
    with pytest.raises(ValueError, match=">= 0"):
        LocalObservation(G, landmarks=-1)
