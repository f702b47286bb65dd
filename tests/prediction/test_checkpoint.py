import io
import random

import numpy as np
import pytest
import torch

from marl_gn.envs import make_env
from marl_gn.errors import FileFormatError
from marl_gn.prediction.checkpoint import (
    CHECKPOINT_FILE,
    env_random_state,
    load_prediction_checkpoint,
    save_prediction_checkpoint,
    set_env_random_state,
)
from marl_gn.prediction.data import collect_trajectories, make_data_policy
from marl_gn.runs.seeding import global_random_states, set_global_random_states

BACKENDS = ["pettingzoo", "torch", "vmas"]


def reloaded(state):
    """``state`` through ``torch.save`` and ``torch.load(weights_only=True)``."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def spread(backend: str, seed: int):
    if backend == "vmas":
        pytest.importorskip("vmas", reason="the vmas backend is optional")
    return make_env(
        "simple_spread", num_agents=3, num_envs=2, max_steps=4, backend=backend, seed=seed
    )


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_environment_given_the_saved_random_state_collects_the_same_episodes(backend):
    """What a resumed run relies on: a new simulator built as the old one, with the old one's
    random state, draws the episodes the old one would have (this test fails by backend when
    the attributes that :func:`env_random_state` reads change)."""
    env = spread(backend, seed=5)
    policy = make_data_policy("random", env)
    collect_trajectories(env, policy)  # the run's first data: the streams have moved on
    state = reloaded(env_random_state(env))
    torch.manual_seed(1)  # the random policy's draws
    expected = collect_trajectories(env, policy)
    other = spread(backend, seed=6)  # its streams elsewhere
    set_env_random_state(other, state)
    torch.manual_seed(1)
    got = collect_trajectories(other, make_data_policy("random", other))
    for name, value in expected.to_dict().items():
        assert torch.equal(getattr(got, name), value), name
    assert not torch.equal(got.state[:, 0], collect_trajectories(env, policy).state[:, 0])


def test_the_global_random_states_round_trip_through_a_weights_only_file():
    random.seed(3), np.random.seed(3), torch.manual_seed(3)
    state = reloaded(global_random_states())
    expected = random.random(), np.random.rand(), torch.rand(2)
    random.seed(4), np.random.seed(4), torch.manual_seed(4)
    set_global_random_states(state)
    got = random.random(), np.random.rand(), torch.rand(2)
    assert got[:2] == expected[:2] and torch.equal(got[2], expected[2])


def test_a_training_checkpoint_is_not_a_prediction_checkpoint(tmp_path):
    from marl_gn.io import atomic_save

    state = {"format": "marl_gn.train/1", "counters": {"frames": 100}}  # marl-gn train's
    path = atomic_save(state, tmp_path / CHECKPOINT_FILE)
    with pytest.raises(FileFormatError, match="is not a marl_gn prediction checkpoint"):
        load_prediction_checkpoint(path)


def test_a_full_disk_is_one_error_that_keeps_the_last_checkpoint(tmp_path, monkeypatch):
    import errno

    import marl_gn.prediction.checkpoint as checkpoint
    from marl_gn.errors import ResourceError

    path = save_prediction_checkpoint(tmp_path / CHECKPOINT_FILE, {"counters": {"iteration": 10}})

    def full(obj, where):
        raise OSError(errno.ENOSPC, "No space left on device", str(where))

    monkeypatch.setattr(checkpoint, "atomic_save", full)
    with pytest.raises(ResourceError) as info:
        save_prediction_checkpoint(path, {"counters": {"iteration": 20}})
    assert str(info.value) == (
        f"writing {path}: the disk is full; the last checkpoint is kept: free space, then "
        f"continue with `marl-gn predict --resume {tmp_path}`"
    )
    assert load_prediction_checkpoint(path)["counters"] == {"iteration": 10}
