"""A trained policy to take away: ``marl-gn export``, ``marl_gn.load_policy``, ``policy_env``."""

import importlib.util
from pathlib import Path

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

import marl_gn
from marl_gn import keys
from marl_gn.config import RecipeError
from marl_gn.control import train
from marl_gn.control.policy import load_run_learner
from marl_gn.errors import FileFormatError

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "run_exported_policy.py"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A tiny quickstart run (GN-MADDPG on local inputs, shared parameters) and its export."""
    from marl_gn.config import load_recipe
    from marl_gn.runs import create_run_dir
    from tests.control.conftest import TINY

    folder = tmp_path_factory.mktemp("run")
    cfg = load_recipe("quickstart", [*TINY, f"run.dir={folder}"], command="train")
    create_run_dir(cfg)
    train(cfg, folder)
    return folder, marl_gn.export_policy(folder, folder / "exported" / "policy.pt")


def _actions(policy, td):
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        return policy(td.clone())[keys.AGENTS, keys.ACTION]


def test_the_exported_policy_acts_as_the_runs_and_holds_no_critic(run):
    folder, path = run
    saved = torch.load(path, weights_only=True)
    assert saved["format"] == "marl_gn.policy/1"
    assert saved["algo"] and all(k.startswith(("actors.", "embedding.")) for k in saved["algo"])
    env = marl_gn.policy_env(path, num_envs=4)
    td = env.reset()
    learner = load_run_learner(folder).policy
    for source in (path, folder, folder / "checkpoint.pt"):
        policy = marl_gn.load_policy(source)
        assert torch.equal(_actions(policy, td), _actions(learner, td))


@pytest.mark.parametrize("num_agents", [3, 6])
def test_the_policy_runs_in_a_plain_torchrl_rollout_at_any_n(run, num_agents):
    _, path = run
    policy = marl_gn.load_policy(path, num_agents=num_agents)
    env = marl_gn.policy_env(path, num_agents=num_agents, num_envs=2)
    assert env.base_env.world.spec.credit == "shared"  # the task's own reward, not the training's
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        rollout = env.rollout(25, policy)
    action = rollout[keys.AGENTS, keys.ACTION]
    assert action.shape == (2, 25, num_agents, 5)
    assert ((action >= 0) & (action <= 1)).all()  # mpe2's action box
    hidden = rollout[keys.AGENTS, "gn_hidden"]
    assert hidden[:, 0].abs().sum() == 0 and hidden[:, 1:].abs().sum() > 0  # carried by the env


def test_the_example_runs_an_exported_policy_without_the_trainer(run):
    _, path = run
    spec = importlib.util.spec_from_file_location("run_exported_policy", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    out = example.run(str(path), num_agents=4, episodes=2)
    assert out["shape"] == (2, 25) and out["agents"] == 4 and out["return"] < 0
    assert "marl_gn.control.trainer" not in EXAMPLE.read_text()


def test_what_cannot_be_a_policy_is_refused(run, tmp_path):
    with pytest.raises(RecipeError, match="neither a policy file"):
        marl_gn.load_policy(tmp_path / "nothing")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a policy")
    with pytest.raises(FileFormatError, match="not a policy file"):
        marl_gn.load_policy(junk)
    with pytest.raises(RecipeError, match="holds no training run"):
        marl_gn.export_policy(tmp_path, tmp_path / "p.pt")


def test_marl_gn_export_writes_the_file(run, tmp_path, capsys):
    from marl_gn.cli import main

    folder, _ = run
    assert main(["export", str(folder), str(tmp_path / "p.pt")]) == 0
    assert "policy: " in capsys.readouterr().out and (tmp_path / "p.pt").is_file()
