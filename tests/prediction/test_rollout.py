import pytest
import torch

from marl_gn.prediction.rollout import (
    constant_state,
    constant_velocity,
    exact_physics,
    position_errors,
    rollout,
    state_errors,
)


def trajectory(data, horizon):
    return data.states_through_time()[:, : horizon + 1], data.action[:, :horizon]


@pytest.mark.parametrize("protocol", ["one_step", "given_velocity", "recursive"])
@pytest.mark.parametrize("n", [3, 10])
def test_the_simulator_itself_rolls_out_with_no_error(spread_data, protocol, n):
    states, actions = trajectory(spread_data[n], 30)
    predicted = rollout(exact_physics, states.double(), actions.double(), protocol=protocol)
    # mpe2 computes in float64 and the recorded states are float32: what remains is rounding,
    # amplified by the stiff contacts; a learnt model's error is 1e-4 to 1 at these horizons
    assert position_errors(predicted, states.double()).max() < 1e-7
    assert state_errors(predicted, states.double()).max() < 1e-7


def test_constant_velocity_is_exact_for_positions_given_true_velocities(spread_data):
    states, actions = trajectory(spread_data[3], 30)
    given = rollout(constant_velocity, states, actions, protocol="given_velocity")
    assert position_errors(given, states).max() < 1e-10
    recursive = rollout(constant_velocity, states, actions, protocol="recursive")
    assert position_errors(recursive, states)[-1] > 1e-3


def test_protocols_feed_the_model_what_they_promise(spread_data):
    states, actions = trajectory(spread_data[3], 5)
    seen = []

    def shift(state, action, hidden):
        seen.append(state.clone())
        count = 0 if hidden is None else hidden + 1
        return state + 1.0, count

    one = rollout(shift, states, actions, protocol="one_step")
    assert all(torch.equal(s, states[:, t]) for t, s in enumerate(seen))
    torch.testing.assert_close(one[:, 1:], states[:, :-1] + 1.0)
    seen.clear()
    rollout(shift, states, actions, protocol="given_velocity")
    for t, s in enumerate(seen):
        assert torch.equal(s[..., :2], states[:, t, :, :2])
        torch.testing.assert_close(s[..., 2:], states[:, 0, :, 2:] + t)
    seen.clear()
    out = rollout(shift, states, actions, protocol="recursive")
    torch.testing.assert_close(out[:, -1], states[:, 0] + 5.0)


def test_constant_state_error_grows_with_the_horizon(spread_data):
    states, actions = trajectory(spread_data[3], 30)
    errors = position_errors(rollout(constant_state, states, actions, protocol="recursive"), states)
    assert errors.shape == (30,) and errors[0] < errors[-1]


def test_bad_protocol_and_lengths():
    states, actions = torch.zeros(1, 4, 3, 4), torch.zeros(1, 3, 3, 5)
    with pytest.raises(ValueError, match="protocol must be one of"):
        rollout(constant_state, states, actions, protocol="teacher")
    with pytest.raises(ValueError, match="H \\+ 1 = 4 steps, got 3"):
        rollout(constant_state, states[:, :3], actions, protocol="recursive")
