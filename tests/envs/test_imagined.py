"""The task's own code on given node states: what the environment gives in those states."""

import pytest
import torch

from marl_gn import keys
from marl_gn.envs import RandomPolicy, make_env
from marl_gn.envs.imagined import ImaginedWorld


def node_states(td, groups):
    return torch.cat([td.get((g, keys.NODE_STATE)) for g in groups], dim=-2)


@pytest.mark.parametrize(
    "task,num_agents,kwargs",
    [
        ("simple_spread", 4, {}),
        ("simple_spread", 3, {"local_ratio": 0.2, "constant_density": True}),
        ("simple_tag", 2, {}),
    ],
)
def test_outputs_and_step_on_loaded_states_equal_the_environments(task, num_agents, kwargs):
    env = make_env(task, num_agents=num_agents, backend="torch", num_envs=3, seed=1, **kwargs)
    world = ImaginedWorld(task, num_agents, task_kwargs=kwargs)
    groups = env.groups
    td = env.rollout(25, RandomPolicy(env.action_spec), break_when_any_done=False)
    now, nxt = node_states(td, groups), node_states(td.get(keys.NEXT), groups)
    b, t = now.shape[:2]
    obs, rewards, terminated = world.outputs(
        nxt.flatten(0, 1), td.get((keys.NEXT, keys.LANDMARK_POS)).flatten(0, 1)
    )
    for g in groups:
        real = td.get((keys.NEXT, g, keys.OBSERVATION)).flatten(0, 1)
        torch.testing.assert_close(obs[g], real, atol=1e-5, rtol=0)
        real = td.get((keys.NEXT, g, keys.REWARD)).flatten(0, 1)
        torch.testing.assert_close(rewards[g], real, atol=1e-5, rtol=0)
    assert not terminated.any()
    actions = {g: td.get((g, keys.ACTION)).flatten(0, 1) for g in groups}
    stepped = world.step(now.flatten(0, 1), td.get(keys.LANDMARK_POS).flatten(0, 1), actions)
    torch.testing.assert_close(stepped, nxt.flatten(0, 1), atol=1e-5, rtol=0)
    assert b * t == stepped.shape[0]


def test_termination_on_success_is_the_tasks():
    world = ImaginedWorld("simple_spread", 3, task_kwargs={"terminate_on_success": True})
    landmarks = torch.rand(2, 3, 2)
    state = torch.cat([torch.zeros(2, 3, 2), landmarks], dim=-1)
    state[1, :, 2:] += 2.0  # far from every landmark
    _, _, terminated = world.outputs(state, landmarks)
    assert terminated.tolist() == [True, False]


@pytest.mark.parametrize("task", ["simple_push", "simple_speaker_listener", "simple_adversary"])
def test_tasks_with_goals_or_messages_are_refused(task):
    with pytest.raises(ValueError, match="node states and landmarks alone"):
        ImaginedWorld(task)
