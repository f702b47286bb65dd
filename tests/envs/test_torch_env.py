"""Torch backend: step-for-step parity with mpe2, start-state distributions, seeding, resets."""

import numpy as np
import pytest
import torch
from torchrl.envs.utils import step_mdp

from marl_gn import keys
from marl_gn.envs import make_env
from marl_gn.envs.mpe2_env import MPE2Env, make_mpe2_raw_env
from marl_gn.envs.torch_env import TorchMPEEnv

TOL = 1e-5  # float32


def _load_mpe2(torch_env: TorchMPEEnv, mpe: MPE2Env):
    """The worlds of ``mpe``'s sub-environments, loaded into ``torch_env``."""
    worlds = [raw.world for raw in mpe.sim_envs]

    def stack(entities, attr):
        rows = [[getattr(x.state, attr) for x in entities(w)] for w in worlds]
        return torch.tensor(np.array(rows))

    return torch_env.set_state(
        pos=stack(lambda w: w.agents, "p_pos"),
        vel=stack(lambda w: w.agents, "p_vel"),
        landmark_pos=stack(lambda w: w.landmarks, "p_pos"),
        goal=torch.from_numpy(mpe._goal.copy()),
        comm=stack(lambda w: w.agents, "c"),
    )


def _max_diff(a, b) -> float:
    if a.dtype == torch.bool:
        return float((a != b).any())
    return float((a.double() - b.double()).abs().max()) if a.numel() else 0.0


def _assert_same(td_mpe, td_torch, groups, where: str, tol: float = TOL) -> None:
    leaves = [keys.OBSERVATION, keys.NODE_STATE, keys.EPISODE_REWARD, *keys.DONE_LEAVES]
    if keys.REWARD in td_mpe[groups[0]].keys():  # noqa: SIM118 (a TensorDict)
        leaves.append(keys.REWARD)
    names = [(g, leaf) for g in groups for leaf in leaves]
    names += [keys.LANDMARK_POS, *keys.DONE_LEAVES]
    names += [(keys.METRICS, m) for m in td_mpe[keys.METRICS].keys()]  # noqa: SIM118
    for name in names:
        a, b = td_mpe[name], td_torch[name]
        assert a.shape == b.shape and a.dtype == b.dtype, (where, name)
        # episode_reward is a float32 running sum on both sides: its rounding grows with it
        scale = max(1.0, float(a.abs().max())) if name[-1] == keys.EPISODE_REWARD else 1.0
        assert _max_diff(a, b) <= tol * scale, (where, name, _max_diff(a, b))


def _parity(task, num_agents=None, *, steps=25, num_envs=4, seed=7, low=0.0, high=1.0, **kw):
    """Same start states and actions on both backends for ``steps`` steps; compare everything."""
    prepare, tol = kw.pop("prepare", None), kw.pop("tol", TOL)
    dtype = kw.pop("dtype", "float64")
    mpe = MPE2Env(task, num_agents=num_agents, num_envs=num_envs, seed=seed, **kw)
    ours = TorchMPEEnv(task, num_agents=num_agents, num_envs=num_envs, seed=0, dtype=dtype, **kw)
    td_m = mpe.reset()
    if prepare is not None:
        prepare(mpe)
        for b in range(num_envs):
            mpe._read_env(b)
        td_m = mpe._output(None)
    td_t = _load_mpe2(ours, mpe)
    groups = mpe.groups
    assert ours.groups == groups
    _assert_same(td_m, td_t, groups, "reset")
    rng = np.random.default_rng(seed)
    ends = []
    for t in range(steps):
        for g in groups:
            shape = mpe.action_spec[g, keys.ACTION].shape
            a = torch.from_numpy(rng.uniform(low, high, shape).astype(np.float32))
            td_m[g, keys.ACTION] = a
            td_t[g, keys.ACTION] = a.clone()
        td_m, td_t = mpe.step(td_m), ours.step(td_t)
        _assert_same(td_m["next"], td_t["next"], groups, f"step {t}", tol)
        ends.append(td_m["next", "done"].clone())
        td_m, td_t = step_mdp(td_m), step_mdp(td_t)
    return torch.stack(ends)


SIZED = [(task, n) for task in ("simple_spread", "simple_tag", "simple_adversary") for n in (3, 10)]


@pytest.mark.parametrize(("task", "n"), [*SIZED, ("simple_speaker_listener", None),
                                         ("simple_push", None)])  # fmt: skip
def test_whole_episode_matches_mpe2(task, n):
    ends = _parity(task, n)
    assert ends[-1].all() and not ends[:-1].any()  # truncated after max_steps, as mpe2


def test_float32_simulation_stays_close_to_mpe2():
    # float32 rounding, amplified by the contact forces; 3e-6 at N = 3 for these episodes
    _parity("simple_spread", 3, dtype="float32", tol=1e-4)
    _parity("simple_push", dtype="float32", tol=1e-4)


def test_out_of_box_actions_are_clipped_as_mpe2_does():
    _parity("simple_spread", 3, steps=10, low=-0.5, high=1.5)
    _parity("simple_speaker_listener", steps=10, low=-0.5, high=1.5)


def test_local_ratio_and_task_options_match_mpe2():
    _parity("simple_spread", 4, steps=10, local_ratio=0.2)
    _parity("simple_tag", 2, steps=10, num_good=3, num_obstacles=1)
    _parity("simple_tag", 1, steps=5, num_good=2)  # edge sizes
    _parity("simple_spread", 1, steps=5)


def _cover_landmarks(mpe):
    for raw in mpe.sim_envs[:2]:  # the other environments stay as they were drawn
        for agent, lm in zip(raw.world.agents, raw.world.landmarks, strict=True):
            agent.state.p_pos = lm.state.p_pos.copy()


def _catch_prey(mpe):
    for raw in mpe.sim_envs[:2]:
        prey = raw.world.agents[-1]
        prey.state.p_pos = raw.world.agents[0].state.p_pos + 0.01


@pytest.mark.parametrize(
    ("task", "prepare"), [("simple_spread", _cover_landmarks), ("simple_tag", _catch_prey)]
)
def test_terminate_on_success_matches_mpe2(task, prepare):
    ends = _parity(task, steps=1, low=0.0, high=0.0, terminate_on_success=True, prepare=prepare)
    assert ends[0, :2].all() and not ends[0, 2:].any()


def _mpe2_starts(task, seeds: int):
    raw = make_mpe2_raw_env(task, None, 25)
    agents, landmarks, goals = [], [], []
    for s in range(seeds):
        raw.reset(seed=s)
        agents.append([a.state.p_pos for a in raw.world.agents])
        landmarks.append([x.state.p_pos for x in raw.world.landmarks])
        first = raw.world.agents[0]
        goal = getattr(first, "_goal_b", None) or getattr(first, "_goal_a", None)
        goals.append(next((i for i, x in enumerate(raw.world.landmarks) if x is goal), -1))
    return torch.tensor(np.array(agents)), torch.tensor(np.array(landmarks)), torch.tensor(goals)


def _std_error(x):
    """Standard error of the sample standard deviation (delta method), per entry."""
    n = len(x)
    return ((x - x.mean(0)).square().var(0) / n).sqrt() / (2 * x.std(0))


@pytest.mark.parametrize(
    "task",
    ["simple_spread", "simple_speaker_listener", "simple_tag", "simple_adversary", "simple_push"],
)
def test_start_distributions_match_mpe2(task):
    n_mpe, n_torch = 2000, 4000
    ref = _mpe2_starts(task, n_mpe)
    env = TorchMPEEnv(task, num_envs=n_torch, seed=1)
    env.reset()
    w = env.world
    ours = (w.pos.double(), w.landmark_pos.double(), w.goal)
    for name, a, b in zip(("agents", "landmarks"), ref[:2], ours[:2], strict=True):
        assert a.shape[1:] == b.shape[1:], name
        for x, y in ((a, b), (a.abs(), b.abs())):  # means and spreads, per entity and axis
            se = (x.var(0) / n_mpe + y.var(0) / n_torch).sqrt()
            assert ((x.mean(0) - y.mean(0)).abs() <= 4.5 * se).all(), name
        se_a, se_b = (_std_error(x) for x in (a, b))
        assert ((a.std(0) - b.std(0)).abs() <= 4.5 * (se_a.square() + se_b.square()).sqrt()).all()
        assert a.abs().max() <= b.abs().max() + 0.01 and b.abs().max() <= a.abs().max() + 0.01
    assert (w.vel == 0).all() and (w.comm == 0).all()
    goals = w.goal
    if (ref[2] == -1).all():
        assert (goals == -1).all()
    else:
        k = int(ref[2].max()) + 1
        freq_ref = torch.bincount(ref[2], minlength=k).double() / n_mpe
        freq = torch.bincount(goals, minlength=k).double() / n_torch
        assert (freq - freq_ref).abs().max() < 0.07
        assert freq.min() > 0.9 / k - 0.05


def test_environment_i_is_seeded_with_seed_plus_i_as_in_mpe2_backend():
    batch = TorchMPEEnv("simple_push", num_envs=4, seed=10)
    one = TorchMPEEnv("simple_push", num_envs=1, seed=12)
    first = batch.reset()
    assert torch.equal(first["agents", "observation"][2], one.reset()["agents", "observation"][0])
    # a partial reset moves only the masked streams: the second episode of environment 2 is
    # the second episode of a lone environment seeded 12, whatever the others did
    mask = torch.tensor([[True], [False], [True], [False]])
    second = batch.reset(first.clone().set("_reset", mask))
    assert torch.equal(second["agents", "observation"][1], first["agents", "observation"][1])
    again = one.reset()
    assert torch.equal(second["agents", "observation"][2], again["agents", "observation"][0])
    assert not torch.equal(second["agents", "observation"][2], first["agents", "observation"][2])


def test_same_seed_same_episodes_and_partial_reset():
    def rollout(seed):
        torch.manual_seed(0)  # the same random actions
        return make_env("simple_adversary", backend="torch", num_envs=3, seed=seed).rollout(30)

    a, b, c = rollout(5), rollout(5), rollout(6)
    for key in [("agents", "observation"), ("next", "adversaries", "reward")]:
        assert torch.equal(a[key], b[key])
        assert not torch.equal(a[key], c[key])
    env = make_env("simple_spread", backend="torch", num_envs=3, seed=0)
    td = env.rollout(5, break_when_any_done=False)
    before = td["next"][:, -1].clone()
    after = env.reset(before.clone().set("_reset", torch.tensor([[False], [True], [False]])))
    keep = torch.tensor([0, 2])
    for key in [("agents", "observation"), ("agents", "episode_reward"), ("agents", "node_state")]:
        assert torch.equal(after[key][keep], before[key][keep])
    assert not torch.equal(after["agents", "observation"][1], before["agents", "observation"][1])
    assert (after["agents", "episode_reward"][1] == 0).all()
    assert (after["agents", "node_state"][1, :, :2] == 0).all()  # velocities restart at zero


def test_set_seed_replays_the_episodes():
    env = make_env("simple_speaker_listener", backend="torch", num_envs=4, seed=0)
    torch.manual_seed(0)  # the rollout's random actions
    first = env.rollout(3)
    env.set_seed(0)
    torch.manual_seed(0)
    again = env.rollout(3)
    assert torch.equal(first["listener", "observation"], again["listener", "observation"])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"task": "simple_spread", "curriculum": True}, "curriculum.*pettingzoo"),
        ({"task": "simple_spread", "local_ratio": 1.5}, "local_ratio"),
        ({"task": "simple_spread", "max_cycles": 3}, "max_cycles"),
        ({"task": "simple_push", "local_ratio": 0.5}, "local_ratio"),
        ({"task": "simple_tag", "num_good": 0}, "num_good"),
        ({"task": "simple_tag", "num_obstacles": 1.5}, "num_obstacles"),
        ({"task": "simple_push", "dtype": "float16"}, "dtype"),
    ],
)
def test_unimplemented_or_bad_task_kwargs_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_env(backend="torch", **kwargs)


def test_frame_shows_the_world():
    env = make_env("simple_tag", backend="torch", num_envs=2, seed=0)
    env.reset()
    frame = env.render(env_index=1)
    assert frame.shape == (700, 700, 3) and frame.dtype == np.uint8
    colours = {tuple(c) for c in np.unique(frame.reshape(-1, 3), axis=0)}
    assert (170, 70, 70) in colours and (70, 170, 70) in colours and (50, 50, 50) in colours


def test_spread_step_is_the_prediction_layers_exact_physics():
    from marl_gn.prediction.physics import mpe_spread_step

    env = TorchMPEEnv("simple_spread", num_agents=6, num_envs=8, seed=3)
    td = env.reset()
    torch.manual_seed(0)
    for _ in range(5):
        state = td["agents", "node_state"]
        td["agents", "action"] = torch.rand(8, 6, 5)
        expected = mpe_spread_step(state, td["agents", "action"])
        td = env.step(td)["next"]
        # the same equations; mpe_spread_step runs in float32 from float32 states
        torch.testing.assert_close(td["agents", "node_state"], expected, atol=1e-5, rtol=0)


def test_a_world_without_obstacles_steps():
    # (the mpe2 backend cannot hold zero landmarks, so no parity here)
    env = make_env("simple_tag", backend="torch", num_envs=2, num_obstacles=0, seed=0)
    td = env.rollout(3)
    assert td["adversaries", "observation"].shape == (2, 3, 3, 12)  # [v, x, others, prey v]
    assert td["next", "landmark_pos"].shape == (2, 3, 0, 2)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("task", ["simple_spread", "simple_tag", "simple_speaker_listener"])
def test_cuda_runs_the_same_episodes_as_the_cpu(task):
    cpu = TorchMPEEnv(task, num_envs=64, seed=3)
    gpu = TorchMPEEnv(task, num_envs=64, seed=3, device="cuda")
    assert gpu.world.pos.is_cuda and gpu.world.geometry().aa_dist.is_cuda
    td_c, td_g = cpu.reset(), gpu.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):  # across an automatic reset
        for g in cpu.groups:
            a = torch.from_numpy(rng.uniform(0, 1, cpu.action_spec[g, "action"].shape))
            td_c[g, "action"], td_g[g, "action"] = a.float(), a.float().cuda()
        out_c, td_c = cpu.step_and_maybe_reset(td_c)
        out_g, td_g = gpu.step_and_maybe_reset(td_g)
        assert out_g.device.type == "cuda"
        _assert_same(out_c["next"], out_g["next"].cpu(), cpu.groups, "cuda")
