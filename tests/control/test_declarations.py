"""An algorithm is one declaration plus its critic view: a toy algorithm registered here trains
through the same recipe, builder, trainer and policy as the shipped ones, and the keys contract
names what a view reads that nothing writes."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDictBase

from marl_gn import keys
from marl_gn.config import RecipeError
from marl_gn.config.algorithms import ALGORITHMS, Algorithm
from marl_gn.control.algorithm import build_algorithm
from marl_gn.control.builders import build_env
from marl_gn.modules import CRITIC_VIEWS, CriticInput
from marl_gn.modules import keys as mkeys


class MeanFieldInput(CriticInput):
    """Mean-field critic (Yang et al. 2018): ``[o_i, a_i, mean_{j != i} a_j]``, a fixed size at
    any N. Only this class and one declaration make the new algorithm."""

    name = "mean_field"

    def size(self, group, dims, embedding_dim):
        return super().size(group, dims, embedding_dim) + dims[group][2]

    def build(self, view, tensordict: TensorDictBase, own):
        replayed = tensordict.get(keys.group_key(view.group, keys.ACTION))
        n = replayed.shape[-2]
        others = (replayed.sum(-2, keepdim=True) - replayed) / max(n - 1, 1)
        return torch.cat([super().build(view, tensordict, own), others], dim=-1)


class ReadsMissingInput(CriticInput):
    """A view that reads a key nothing writes."""

    name = "reads_missing"

    def in_keys(self, group, groups, obs_leaf):
        return [*super().in_keys(group, groups, obs_leaf), (group, "mean_action")]


def _register(monkeypatch, view: CriticInput, spec: Algorithm) -> None:
    monkeypatch.setitem(CRITIC_VIEWS, view.name, view)
    monkeypatch.setitem(ALGORITHMS._items, spec.name, spec)


@pytest.fixture
def mean_field(monkeypatch):
    spec = Algorithm("mf_ddpg", critic_view="mean_field", summary="mean-field critics")
    _register(monkeypatch, MeanFieldInput(), spec)
    return spec


def test_a_registered_toy_algorithm_trains_from_a_recipe(mean_field, tiny, tmp_path):
    from marl_gn.control import train
    from marl_gn.runs import read_metrics

    cfg = tiny("control.algorithm=mf_ddpg")  # the schema takes the registered name
    result = train(cfg, tmp_path)
    metrics = read_metrics(tmp_path)
    assert result.updates > 0 and result.frames == cfg.control.total_frames
    assert all(torch.isfinite(torch.tensor(v)) for _, v in metrics["train/loss_value"])
    torch.manual_seed(0)
    algo = build_algorithm(cfg, build_env(cfg))
    assert algo.spec is mean_field and algo.embedding is None and not algo.cross_group_targets
    view = algo.critic_views()[keys.AGENTS]
    assert view.view == "mean_field"
    n, obs, act = 3, 18, 5
    head = algo.losses[keys.AGENTS].value_network
    assert head.in_keys == [(keys.AGENTS, keys.OBSERVATION), (keys.AGENTS, keys.ACTION)]
    from tensordict import TensorDict

    td = TensorDict(
        {
            (keys.AGENTS, keys.OBSERVATION): torch.randn(4, n, obs),
            (keys.AGENTS, keys.ACTION): torch.rand(4, n, act),
        },
        [4],
    )
    critic_input = head(td.clone())[keys.AGENTS, mkeys.CRITIC_INPUT]
    assert critic_input.shape == (4, n, obs + 2 * act)
    q = (keys.AGENTS, mkeys.STATE_ACTION_VALUE)
    moved = td.clone()
    moved[keys.AGENTS, keys.ACTION][:, 0] += 0.5  # agent 0's action reaches every critic
    assert (head(moved)[q] - head(td.clone())[q]).abs().amax(dim=(0, 2)).gt(1e-6).all()


def test_a_toy_algorithm_needs_no_name_anywhere_else(mean_field, tiny):
    """The config checks ask the declaration: the embedding's checks do not apply to it."""
    from marl_gn.config.checks import check_control

    check_control(tiny("control.algorithm=mf_ddpg", "control.embedding.mode=frozen"))
    with pytest.raises(RecipeError, match="control.embedding.checkpoint"):
        check_control(tiny("control.algorithm=gn_maddpg", "control.embedding.mode=frozen"))


def test_an_actor_update_the_declaration_does_not_take_is_refused(monkeypatch, tiny):
    spec = Algorithm("own_only", critic_view="ddpg", summary="x", actor_updates=("own",))
    monkeypatch.setitem(ALGORITHMS._items, spec.name, spec)
    with pytest.raises(RecipeError, match="control.actor_update.*own_only takes own"):
        from marl_gn.config.checks import check_control

        check_control(tiny("control.algorithm=own_only", "control.actor_update=joint"))


def test_a_key_that_a_view_reads_and_nothing_writes_is_named_at_build(monkeypatch, tiny):
    spec = Algorithm("broken", critic_view="reads_missing", summary="x")
    _register(monkeypatch, ReadsMissingInput(), spec)
    cfg = tiny("control.algorithm=broken")
    with pytest.raises(ValueError) as err:
        build_algorithm(cfg, build_env(cfg))
    message = str(err.value)
    assert "the critic of group 'agents'" in message
    assert "critic view 'reads_missing'" in message and "('agents', 'mean_action')" in message
    assert "('agents', 'observation')" in message  # what is there


def test_a_declaration_that_disagrees_with_its_view_is_named(monkeypatch, tiny):
    spec = Algorithm("no_embedding", critic_view="gn_maddpg", summary="x")
    monkeypatch.setitem(ALGORITHMS._items, spec.name, spec)
    cfg = tiny("control.algorithm=no_embedding")
    with pytest.raises(ValueError, match="reads the GN embedding, and the algorithm has none"):
        build_algorithm(cfg, build_env(cfg))
    spec = Algorithm("no_view", critic_view="nowhere", summary="x")
    monkeypatch.setitem(ALGORITHMS._items, spec.name, spec)
    with pytest.raises(ValueError, match="unknown critic view 'nowhere'"):
        build_algorithm(tiny("control.algorithm=no_view"), build_env(cfg))


def test_an_unknown_algorithm_lists_the_registered_ones(tiny):
    with pytest.raises(RecipeError, match="allowed: ddpg, gn_maddpg, maddpg"):
        tiny("control.algorithm=iddpg")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"name": "", "critic_view": "ddpg"}, "name and critic_view are required"),
        ({"name": "x", "critic_view": "ddpg", "actor_updates": ("mine",)}, "actor_updates"),
        ({"name": "x", "critic_view": "ddpg", "actor_updates": ()}, "actor_updates"),
    ],
)
def test_a_bad_declaration_is_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Algorithm(summary="x", **kwargs)


def test_the_shipped_declarations_say_what_the_code_asks():
    ddpg, maddpg, gn = ALGORITHMS["ddpg"], ALGORITHMS["maddpg"], ALGORITHMS["gn_maddpg"]
    assert (ddpg.has_embedding, maddpg.has_embedding, gn.has_embedding) == (False, False, True)
    assert gn.hidden_state and not maddpg.hidden_state
    assert (ddpg.compilable, maddpg.compilable, gn.compilable) == (True, True, False)
    assert CRITIC_VIEWS["maddpg"].reads_other_groups and not CRITIC_VIEWS["ddpg"].reads_other_groups
    assert CRITIC_VIEWS["gn_maddpg"].reads_embedding and not CRITIC_VIEWS["maddpg"].reads_embedding


def test_no_algorithm_name_is_compared_outside_its_declaration():
    """Code asks a declaration or a view what it can do, never which algorithm it is: no string
    of an algorithm name in a comparison (``==``, ``!=``, ``in``) in the library."""
    import ast
    from pathlib import Path

    import marl_gn

    names = set(ALGORITHMS)
    root = Path(marl_gn.__file__).parent
    found = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Compare):
                continue
            for side in [node.left, *node.comparators]:
                consts = [side] if isinstance(side, ast.Constant) else []
                if isinstance(side, ast.Tuple | ast.List | ast.Set):
                    consts = [e for e in side.elts if isinstance(e, ast.Constant)]
                if any(c.value in names for c in consts):
                    found.append(f"{path.relative_to(root.parent)}:{node.lineno}")
    assert not found, f"algorithm names compared: {found}"
