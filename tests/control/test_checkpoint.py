"""Checkpoints survive a kill during writing; random states and buffers round-trip."""

import random
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from marl_gn.control.builders import build_replay_buffer
from marl_gn.control.checkpoint import (
    buffer_state,
    load_buffer_state,
    load_checkpoint,
    rng_state,
    save_checkpoint,
    set_rng_state,
)

WRITER = """
import sys, torch
from marl_gn.control.checkpoint import save_checkpoint
path, i = sys.argv[1], 0
print("ready", flush=True)
while True:
    i += 1
    save_checkpoint(path, {"counters": {"frames": i}, "w": torch.full((4_000_000,), float(i))})
"""


def test_a_kill_during_writing_leaves_a_whole_checkpoint(tmp_path):
    path = tmp_path / "checkpoint.pt"
    save_checkpoint(path, {"counters": {"frames": 0}, "w": torch.zeros(4_000_000)})
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "ready"
    time.sleep(1.5)  # several 16 MB writes in flight
    proc.kill()
    proc.wait()
    state = load_checkpoint(path)  # the last complete one, never a torn file
    assert torch.all(state["w"] == state["counters"]["frames"])


def test_random_states_round_trip():
    saved = rng_state()
    a = (torch.rand(3), np.random.rand(3), random.random())
    set_rng_state(saved)
    b = (torch.rand(3), np.random.rand(3), random.random())
    assert torch.equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]


def test_prioritized_buffer_round_trips_with_its_priorities(tmp_path):
    from marl_gn.config import load_recipe

    cfg = load_recipe({}, ["control.replay.prioritized=true", "control.replay.size=2000"])
    buffer = build_replay_buffer(cfg)
    buffer.extend(TensorDict({"x": torch.arange(50.0)}, [50]))
    buffer.update_priority(torch.arange(50), torch.linspace(0.1, 5.0, 50))
    path = save_checkpoint(tmp_path / "c.pt", {"buffer": buffer_state(buffer)})
    again = build_replay_buffer(cfg)
    load_buffer_state(again, load_checkpoint(path)["buffer"])
    np.random.seed(0)  # TorchRL's prioritized sampler draws from NumPy's global RNG
    a = buffer.sample()
    np.random.seed(0)
    b = again.sample()
    assert torch.equal(a["x"], b["x"]) and torch.allclose(
        a["priority_weight"], b["priority_weight"]
    )


def test_training_state_round_trips_into_freshly_built_objects(tmp_path, tiny):
    """save_training / restore_training: weights, optimizer moments, buffer and counters."""
    from marl_gn.control.trainer import build_training
    from marl_gn.control.training import TIME_SPLIT

    cfg = tiny("control.algorithm=gn_maddpg")
    run = build_training(cfg, tmp_path)
    for p in run.algo.parameters():  # something no fresh build has
        p.data.add_(0.5)
    run.buffer.extend(TensorDict({"x": torch.arange(40.0)}, batch_size=[40]))
    run.counters.update(frames=1234, updates=7, batches=5)
    run.wandb_id = "abc123"
    run.save(elapsed_s=9.5)

    fresh = build_training(cfg, tmp_path)  # built anew: not the shifted weights
    assert not all(
        torch.equal(a, b)
        for a, b in zip(
            run.algo.state_dict().values(), fresh.algo.state_dict().values(), strict=True
        )
    )
    rng = fresh.restore()
    split = dict.fromkeys(TIME_SPLIT, 0.0)  # the seconds of each part of the run
    assert fresh.counters == {"frames": 1234, "updates": 7, "batches": 5, "elapsed_s": 9.5, **split}
    assert fresh.wandb_id == "abc123" and set(rng) == {"torch", "numpy", "python"}
    for name, value in run.algo.state_dict().items():
        assert torch.equal(value, fresh.algo.state_dict()[name]), name
    assert len(fresh.buffer) == 40
    assert torch.equal(fresh.buffer[:]["x"].sort().values, torch.arange(40.0))
    assert (
        fresh.optimizers["actor"].state_dict()["param_groups"]
        == run.optimizers["actor"].state_dict()["param_groups"]
    )


def test_another_runs_checkpoint_is_refused_naming_the_first_weight_that_differs(tmp_path, tiny):
    from marl_gn.control.trainer import build_training
    from marl_gn.errors import FileFormatError

    build_training(tiny("env.num_agents=4"), tmp_path).save(elapsed_s=1.0)  # 4 agents' MADDPG
    with pytest.raises(FileFormatError) as err:
        build_training(tiny("env.num_agents=3"), tmp_path).restore()
    message = str(err.value)
    assert "does not fit the run's recipe.yaml (" in message and "TensorDict" not in message
    assert "in the file," in message and "for the recipe)" in message  # the shapes named
    assert message.endswith("or start a new run with `marl-gn train`")


def test_without_the_buffer_the_restored_buffer_stays_empty(tmp_path, tiny):
    from marl_gn.control.trainer import build_training

    cfg = tiny("control.checkpoint.save_buffer=false")
    run = build_training(cfg, tmp_path)
    run.buffer.extend(TensorDict({"x": torch.arange(4.0)}, batch_size=[4]))
    run.save(elapsed_s=1.0)
    assert load_checkpoint(run.checkpoint_path)["buffer"] is None
    fresh = build_training(cfg, tmp_path)
    fresh.restore()
    assert len(fresh.buffer) == 0


def _empty(size):
    from marl_gn.config import load_recipe

    return build_replay_buffer(load_recipe({}, [f"control.replay.size={size}"]))


def _filled(size, rows):
    buffer = _empty(size)
    buffer.extend(
        TensorDict({"x": torch.arange(float(rows)), ("n", "y"): torch.ones(rows, 3)}, [rows])
    )
    return buffer


def test_a_buffer_that_is_not_full_saves_its_rows_only_and_fills_on_after_a_restore(tmp_path):
    buffer = _filled(size=100_000, rows=30)
    path = save_checkpoint(tmp_path / "c.pt", {"buffer": buffer_state(buffer)})
    assert path.stat().st_size < 20_000  # 30 rows, not 100,000 pre-allocated ones (2 MB)
    again = _empty(size=100_000)
    load_buffer_state(again, load_checkpoint(path)["buffer"])
    assert len(again) == 30 and again.storage.max_size == 100_000
    assert torch.equal(again.storage[:30]["x"], buffer.storage[:30]["x"])
    more = TensorDict({"x": torch.full((5,), -1.0), ("n", "y"): torch.zeros(5, 3)}, [5])
    buffer.extend(more)
    again.extend(more.clone())  # the writer goes on where it was
    assert len(again) == 35
    assert torch.equal(again.storage[:35]["x"], buffer.storage[:35]["x"])


def test_a_full_buffer_round_trips_whole(tmp_path):
    buffer = _filled(size=20, rows=50)  # wrapped around: the cursor is in the middle
    path = save_checkpoint(tmp_path / "c.pt", {"buffer": buffer_state(buffer)})
    again = _empty(size=20)
    load_buffer_state(again, load_checkpoint(path)["buffer"])
    assert len(again) == 20 and torch.equal(again.storage[:]["x"], buffer.storage[:]["x"])
    more = TensorDict({"x": torch.full((3,), -1.0), ("n", "y"): torch.zeros(3, 3)}, [3])
    buffer.extend(more)
    again.extend(more.clone())
    assert torch.equal(again.storage[:]["x"], buffer.storage[:]["x"])
