"""make_env: the layout of specs and rollouts for every task and backend, and argument errors."""

import sys

import pytest
import torch
from tensordict.nn import TensorDictModule
from torchrl.envs.utils import check_env_specs
from torchrl.modules import MultiAgentMLP
from torchrl.objectives import DDPGLoss

from marl_gn import keys
from marl_gn.envs import get_task, make_env

from .conftest import BACKENDS, TASKS

GROUPS = {
    "simple_spread": {"agents": 3},
    "simple_speaker_listener": {"speaker": 1, "listener": 1},
    "simple_tag": {"adversaries": 3, "agents": 1},
    "simple_adversary": {"adversaries": 1, "agents": 2},
    "simple_push": {"adversaries": 1, "agents": 1},
}


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("task", TASKS)
def test_specs_and_rollout_layout(task, backend):
    env = make_env(task, backend=backend, num_envs=2, max_steps=4, seed=0)
    check_env_specs(env)
    assert env.groups == list(GROUPS[task])
    td = env.rollout(6, break_when_any_done=False)
    assert td.batch_size == (2, 6)
    nxt = td["next"]
    for g, n in GROUPS[task].items():
        obs_dim = env.observation_spec[g, "observation"].shape[-1]
        assert td[g, "observation"].shape == (2, 6, n, obs_dim)
        assert td[g, "observation"].dtype == torch.float32
        assert nxt[g, "node_state"].shape == (2, 6, n, 4)
        assert nxt[g, "reward"].shape == (2, 6, n, 1)
        assert nxt[g, "reward"].dtype == torch.float32
        for leaf in keys.DONE_LEAVES:
            assert nxt[g, leaf].shape == (2, 6, n, 1)
            assert nxt[g, leaf].dtype == torch.bool
        spec = env.action_spec[g, "action"]
        action = td[g, "action"]
        assert action.shape == (2, 6, n, spec.shape[-1])
        low, high = spec.space.low[:, None], spec.space.high[:, None]
        assert (action >= low).all() and (action <= high).all()
        # episode_reward is the running sum of the reward, restarting after max_steps
        r = nxt[g, "reward"]
        expected = torch.cat([r[:, :4].cumsum(1), r[:, 4:].cumsum(1)], dim=1)
        torch.testing.assert_close(nxt[g, "episode_reward"], expected)
    assert nxt["done"].shape == (2, 6, 1)
    assert nxt["truncated"][:, 3].all() and not nxt["truncated"][:, :3].any()
    assert not nxt["terminated"].any()
    assert set(nxt["metrics"].keys()) == set(get_task(task).metrics)
    assert nxt["landmark_pos"].shape[-1] == 2


@pytest.mark.parametrize("backend", BACKENDS)
def test_action_bounds(backend):
    env = make_env("simple_spread", backend=backend)
    spec = env.action_spec["agents", "action"]
    if backend in ("pettingzoo", "torch"):  # mpe2: [no-op, left, right, down, up] in [0, 1]
        assert spec.shape == (1, 3, 5)
        assert (spec.space.low == 0).all() and (spec.space.high == 1).all()
    else:  # VMAS: 2-D force in [-1, 1]
        assert spec.shape == (1, 3, 2)
        assert (spec.space.low == -1).all() and (spec.space.high == 1).all()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.filterwarnings("ignore:No target network updater")
def test_ddpg_loss_accepts_group_keys(backend):
    env = make_env("simple_spread", backend=backend, num_envs=2, seed=0)
    obs_dim = env.observation_spec["agents", "observation"].shape[-1]
    act_dim = env.action_spec["agents", "action"].shape[-1]
    actor = TensorDictModule(
        MultiAgentMLP(obs_dim, act_dim, 3, centralized=False, share_params=True, depth=1),
        in_keys=[("agents", "observation")],
        out_keys=[("agents", "action")],
    )

    class Critic(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.mlp = MultiAgentMLP(
                obs_dim + act_dim, 1, 3, centralized=True, share_params=True, depth=1
            )

        def forward(self, obs, act):
            return self.mlp(torch.cat([obs, act], -1))

    critic = TensorDictModule(
        Critic(),
        in_keys=[("agents", "observation"), ("agents", "action")],
        out_keys=[("agents", "state_action_value")],
    )
    loss = DDPGLoss(actor, critic, delay_actor=False, delay_value=True)
    loss.set_keys(
        state_action_value=("agents", "state_action_value"),
        reward=("agents", "reward"),
        done=("agents", "done"),
        terminated=("agents", "terminated"),
    )
    out = loss(env.rollout(3).reshape(-1))
    assert torch.isfinite(out["loss_actor"] + out["loss_value"])


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"task": "simple_nope"}, ValueError, "task"),
        ({"task": "simple_spread", "backend": "gym"}, ValueError, "backend"),
        ({"task": "simple_spread", "num_agents": 0}, ValueError, "num_agents"),
        ({"task": "simple_push", "num_agents": 3}, ValueError, "num_agents"),
        ({"task": "simple_spread", "num_envs": 0}, ValueError, "num_envs"),
        ({"task": "simple_spread", "max_steps": 0}, ValueError, "max_steps"),
        ({"task": "simple_spread", "bogus": 1}, ValueError, "bogus"),
        ({"task": "simple_spread", "max_cycles": 3}, ValueError, "max_cycles"),
    ],
)
def test_bad_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        make_env(**kwargs)


def test_missing_vmas_names_the_package(monkeypatch):
    monkeypatch.setitem(sys.modules, "vmas", None)  # what `import vmas` sees when it is absent
    with pytest.raises(ImportError, match="'vmas'"):
        make_env("simple_spread", backend="vmas")


@pytest.mark.parametrize("backend", BACKENDS)
def test_collector_runs_with_auto_resets(backend):
    from torchrl.collectors import Collector

    from marl_gn.envs import RandomPolicy

    env = make_env("simple_spread", backend=backend, num_envs=2, max_steps=5, seed=0)
    collector = Collector(
        env,
        RandomPolicy(env.action_spec),
        frames_per_batch=24,
        total_frames=24,
        auto_register_policy_transforms=False,
    )
    batch = next(iter(collector))
    collector.shutdown()
    assert batch.batch_size == (2, 12)
    done = batch["next", "done"].squeeze(-1)
    assert done.sum() == 4  # two episodes of 5 steps per env
    # episode_reward restarts after every reset
    assert (batch["agents", "episode_reward"][:, 5] == 0).all()
