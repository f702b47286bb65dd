"""The task registry."""

import pytest

from marl_gn.envs.tasks import TASKS, get_task, group_indices


def test_size_kwargs_per_backend():
    assert get_task("simple_adversary").size_kwargs(3, "vmas") == {
        "n_agents": 4,
        "n_adversaries": 1,
    }
    assert get_task("simple_tag").size_kwargs(None, "pettingzoo") == {"num_adversaries": 3}
    assert get_task("simple_push").size_kwargs(None, "vmas") == {}


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_bad_num_agents(bad):
    with pytest.raises(ValueError, match="num_agents"):
        get_task("simple_spread").size_kwargs(bad, "pettingzoo")


def test_unknown_task_lists_known_ones():
    with pytest.raises(ValueError, match="simple_spread"):
        get_task("spread")


def test_group_indices():
    spec = TASKS["simple_tag"]
    names = ["adversary_0", "adversary_1", "agent_0"]
    assert group_indices(spec, names) == {"adversaries": [0, 1], "agents": [2]}
    with pytest.raises(RuntimeError, match="groups"):
        group_indices(spec, ["agent_0", "adversary_0"])
