"""The step shared by every backend (:class:`marl_gn.envs.base.MPEEnvBase`): non-finite actions."""

import pytest
import torch

from marl_gn.envs import NonFiniteActionError, make_env

from .conftest import BACKENDS


def _actions(env, seed=0):
    torch.manual_seed(seed)
    return env.action_spec.rand()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_actions_are_refused_before_any_world_moves(backend, bad):
    env, twin = (
        make_env("simple_tag", num_agents=2, backend=backend, num_envs=3, seed=0) for _ in range(2)
    )
    td, ref = env.reset(), twin.reset()
    actions = _actions(env)
    poisoned = actions.clone()
    poisoned["adversaries", "action"][1, 0, :2] = bad  # 2 values of environment 1's predator 0
    with pytest.raises(NonFiniteActionError) as err:
        env.step(td.update(poisoned))
    message = str(err.value)
    n = poisoned["adversaries", "action"].numel()
    assert f"group 'adversaries': 2 of {n} action values are NaN or Inf" in message
    assert "environment(s) [1] of 3" in message and "'agents'" not in message  # prey fine
    out = env.step(td.update(actions))["next"]  # the refused step changed nothing
    expected = twin.step(ref.update(actions))["next"]
    for key in [("adversaries", "observation"), ("agents", "reward"), ("agents", "node_state")]:
        torch.testing.assert_close(out[key], expected[key], rtol=0, atol=0)
    assert torch.isfinite(out["adversaries", "observation"]).all()
