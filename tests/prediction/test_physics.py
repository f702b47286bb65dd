import pytest
import torch

from marl_gn.prediction.physics import SpreadPhysics, mpe_spread_step


@pytest.mark.parametrize("n", [3, 10])
def test_exact_physics_reproduces_mpe2_steps(spread_data, n):
    data = spread_data[n]
    predicted = mpe_spread_step(data.state.double(), data.action.double())
    torch.testing.assert_close(predicted, data.next_state.double(), rtol=0, atol=1e-5)


def test_positions_move_with_the_old_velocity_and_collisions_push_apart():
    physics = SpreadPhysics()
    state = torch.tensor([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.2, 0.0]])  # overlapping agents
    nxt = mpe_spread_step(state, torch.zeros(2, 5))
    assert torch.allclose(nxt[:, 2:], state[:, 2:] + state[:, :2] * physics.dt)
    assert nxt[1, 0] > 0 and nxt[0, 0] < 1.0 * (1 - physics.damping)  # pushed apart along x


def test_agents_far_apart_do_not_interact():
    state = torch.tensor([[0.0, 0.0, -5.0, 0.0], [0.0, 0.0, 5.0, 0.0]])
    assert torch.equal(mpe_spread_step(state, torch.zeros(2, 5)), state)
