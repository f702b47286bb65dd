"""simple_spread's world scale on the torch backend: starts in [-s, s]^2, the same task rules."""

import math

import numpy as np
import pytest
import torch

from marl_gn import keys
from marl_gn.envs import make_env
from marl_gn.envs.torch_env import TorchMPEEnv

from .conftest import requires_vmas


def _starts(num_agents: int, num_envs: int = 64, **kw) -> tuple[torch.Tensor, torch.Tensor]:
    env = TorchMPEEnv("simple_spread", num_agents=num_agents, num_envs=num_envs, seed=3, **kw)
    env.reset()
    return env.world.pos, env.world.landmark_pos


def test_default_is_mpe2s_world():
    env = TorchMPEEnv("simple_spread", num_agents=3, seed=0)
    assert env.world.spec.world_scale == 1.0
    pos, lm = _starts(3)
    for kw in ({"world_scale": 1.0}, {"constant_density": False}, {"constant_density": True}):
        pos_kw, lm_kw = _starts(3, **kw)  # sqrt(3 / 3) = 1: mpe2's world as well
        assert torch.equal(pos_kw, pos) and torch.equal(lm_kw, lm), kw


@pytest.mark.parametrize(
    ("num_agents", "kw", "scale"),
    [
        (12, {"constant_density": True}, 2.0),
        (27, {"constant_density": True}, 3.0),
        (5, {"world_scale": 2.5}, 2.5),
    ],
)
def test_starts_are_mpe2s_draws_times_the_scale(num_agents, kw, scale):
    env = TorchMPEEnv("simple_spread", num_agents=num_agents, num_envs=64, seed=3, **kw)
    assert env.world.spec.world_scale == pytest.approx(scale, rel=1e-15)
    pos, lm = _starts(num_agents)
    pos_s, lm_s = _starts(num_agents, **kw)
    assert torch.equal(pos_s, pos * env.world.spec.world_scale)
    assert torch.equal(lm_s, lm * env.world.spec.world_scale)
    for x in (pos_s, lm_s):
        assert float(x.abs().max()) <= scale and float(x.abs().max()) > 0.9 * scale


def test_constant_density_spread_grows_as_sqrt_n_and_crowding_does_not():
    stds, touching = {}, {}
    for n in (3, 12, 48):
        for dense in (False, True):
            env = TorchMPEEnv(
                "simple_spread", num_agents=n, num_envs=4800 // n, seed=0, constant_density=dense
            )
            env.reset()
            stds[n, dense] = float(env.world.pos.std())
            touching[n, dense] = float(env.world.geometry().touch_counts.float().mean())
    for n in (12, 48):  # uniform in [-s, s]: std s / sqrt(3), s = sqrt(N / 3)
        assert stds[n, True] / stds[3, True] == pytest.approx(math.sqrt(n / 3), rel=0.05)
        assert stds[n, False] == pytest.approx(stds[3, False], rel=0.05)
    # other agents each agent touches at the start: about N / 3 times as many in mpe2's world
    assert touching[48, False] > 5 * touching[3, False]
    assert touching[48, True] < 2 * touching[3, True]


def test_reward_and_observation_are_the_same_functions():
    # agents at (0, 0) and (3, 0), landmarks at (0, 0.5) and (3, 0); no-op actions, at rest
    pos = torch.tensor([[[0.0, 0.0], [3.0, 0.0]]])
    landmarks = torch.tensor([[[0.0, 0.5], [3.0, 0.0]]])
    out = {}
    for kw in ({}, {"world_scale": 3.0}):
        env = TorchMPEEnv("simple_spread", num_agents=2, num_envs=1, seed=0, **kw)
        td = env.set_state(pos=pos, vel=torch.zeros(1, 2, 2), landmark_pos=landmarks)
        td[keys.AGENTS, keys.ACTION] = torch.zeros(1, 2, 5)
        out[bool(kw)] = env.step(td)["next"]
    a, b = out[False], out[True]
    for key in [(keys.AGENTS, keys.OBSERVATION), (keys.AGENTS, keys.REWARD), keys.LANDMARK_POS]:
        assert torch.equal(a[key], b[key]), key
    # G = -(0.5 + 0), no collisions, local_ratio 0.5: -0.25 for both agents
    assert b[keys.AGENTS, keys.REWARD].flatten().tolist() == [-0.25, -0.25]
    # [v, x, landmarks - x, other - x, comm]
    expected = [0.0, 0.0, 3.0, 0.0, -3.0, 0.5, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0]
    assert b[keys.AGENTS, keys.OBSERVATION][0, 1].tolist() == expected


def test_frame_frames_the_larger_world():
    env = make_env("simple_spread", num_agents=6, backend="torch", seed=0, world_scale=4.0)
    env.reset()
    assert float(env.world.pos.abs().max()) > 1.5  # outside mpe2's [-1, 1]^2
    frame = env.render()
    # the camera follows the largest coordinate: every agent is drawn, none cut off at the edge
    blue = (frame == np.array([70, 70, 170], np.uint8)).all(-1)  # mpe2's agent colour x 200
    assert blue.any() and not (
        blue[0].any() or blue[-1].any() or blue[:, 0].any() or blue[:, -1].any()
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"world_scale": 0.0}, "world_scale must be a number > 0"),
        ({"world_scale": float("inf")}, "world_scale must be a number > 0"),
        ({"world_scale": "2"}, "world_scale must be a number > 0"),
        ({"world_scale": True}, "world_scale must be a number > 0"),
        ({"constant_density": "yes"}, "constant_density must be true or false"),
        ({"constant_density": True, "world_scale": 2.0}, "world_scale or constant_density"),
    ],
)
def test_bad_values_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_env("simple_spread", backend="torch", **kwargs)


@pytest.mark.parametrize(
    ("task", "backend", "owner"),
    [
        ("simple_spread", "pettingzoo", "mpe2 simple_spread_v3"),
        pytest.param("simple_spread", "vmas", "VMAS simple_spread", marks=requires_vmas),
        ("simple_tag", "torch", "the torch backend's simple_tag"),
    ],
)
@pytest.mark.parametrize("name", ["world_scale", "constant_density"])
def test_other_backends_and_tasks_refuse_it(task, backend, owner, name):
    value = {"world_scale": 2.0, "constant_density": True}[name]
    match = f"{name} is an option of the torch backend's simple_spread .*; {owner} does not"
    with pytest.raises(ValueError, match=match):
        make_env(task, backend=backend, **{name: value})
