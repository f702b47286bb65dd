"""examples/gn_critic_vmas.py: marl_gn's GN-embedding critic trained by a plain TorchRL script on
TorchRL's own VmasEnv, nothing of marl_gn.envs (run in-process: the imports are paid once)."""

import ast
import importlib
import importlib.util
from pathlib import Path

import pytest
import torch

from marl_gn import keys

pytest.importorskip("vmas", reason="the example runs TorchRL's VmasEnv (pip install vmas)")

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "gn_critic_vmas.py"


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("gn_critic_vmas", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_it_imports_public_names_of_marl_gn_modules_only():
    tree = ast.parse(EXAMPLE.read_text())
    plain = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    assert not [name for name in plain if name.startswith("marl_gn")]
    imported = [
        (n.module, a.name)
        for n in ast.walk(tree)
        if isinstance(n, ast.ImportFrom) and n.module.startswith("marl_gn")
        for a in n.names
    ]
    assert imported and {m for m, _ in imported} == {"marl_gn.modules"}  # nothing of envs
    public = importlib.import_module("marl_gn.modules").__all__
    assert [name for _, name in imported if name not in public] == []


def test_options_given_beside_tiny_win_over_its_defaults(example):
    args = example.parse_args(["--tiny", "--agents", "4"])
    assert args.agents == 4 and args.frames == example.TINY["frames"]
    assert example.parse_args([]).frames > example.TINY["frames"]


def test_node_state_is_the_simulators_velocity_then_position(example):
    env = example.make_env(example.parse_args(["--tiny", "--agents", "3"]), 2, seed=0)
    td = env.rollout(3)  # random actions: the agents move
    node = td["next", example.GROUP, keys.NODE_STATE][:, -1]  # [envs, agents, 4] after step 3
    agents = env.base_env._env.agents  # the VMAS simulator's own state (the oracle)
    vel = torch.stack([a.state.vel for a in agents], dim=1)
    pos = torch.stack([a.state.pos for a in agents], dim=1)
    assert vel.abs().sum() > 0
    assert torch.equal(node[..., keys.VEL_SLICE], vel)
    assert torch.equal(node[..., keys.POS_SLICE], pos)


def test_trained_policy_beats_the_untrained_one_on_the_same_episodes(example):
    result = example.main(["--tiny"])
    tiny = example.TINY
    assert result["frames"] == tiny["frames"]
    batches = tiny["frames"] // (tiny["envs"] * tiny["max_steps"])
    first = tiny["warmup"] // (tiny["envs"] * tiny["max_steps"])  # the batch it starts
    assert result["updates"] == (batches - first + 1) * tiny["updates"]
    # measured on seeds 0-8: untrained -0.06..0.06, trained 0.17..1.19 (seed 0: -0.04 -> 0.66)
    assert result["eval_return"] > result["eval_return_untrained"] + 0.05
