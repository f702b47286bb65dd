import pytest
import torch

from marl_gn.prediction.models import (
    MODEL_NAMES,
    PREDICTOR_MODELS,
    Predictor,
    embedding_statistics,
    model_kwargs,
    state_step,
)
from marl_gn.prediction.rollout import rollout


def make(name, n, in_features=9, out_features=4, edge_features=False):
    torch.manual_seed(0)
    kwargs = model_kwargs(
        name,
        num_agents=n,
        in_features=in_features,
        out_features=out_features,
        edge_features=edge_features,
    )
    return Predictor(name, kwargs).double()


def test_registry_and_recipe_choices_agree():
    from typing import get_args, get_type_hints

    from marl_gn.config.predict import PredictModelConfig

    assert set(get_args(get_type_hints(PredictModelConfig)["name"])) == set(PREDICTOR_MODELS)
    assert set(MODEL_NAMES) == set(PREDICTOR_MODELS)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_interface_and_recurrence(name):
    p = make(name, 3)
    out, hidden = p(torch.zeros(2, 5, 3, 9, dtype=torch.float64))
    assert out.shape == (2, 5, 3, 4)
    assert (hidden is not None) == (name == "gn") == p.recurrent


@pytest.mark.parametrize("n", [3, 10])
@pytest.mark.parametrize("name", MODEL_NAMES)
def test_permuting_agents_permutes_graph_predictions_but_not_the_mlps(spread_data, name, n):
    data = spread_data[n]
    states = data.states_through_time()[:, :11].double()
    actions = data.action[:, :10].double()
    perm = torch.roll(torch.arange(n), 1)
    step = state_step(make(name, n), torch.full((4,), 0.1, dtype=torch.float64))
    with torch.no_grad():
        base = rollout(step, states, actions, protocol="recursive")
        permuted = rollout(step, states[:, :, perm], actions[:, :, perm], protocol="recursive")
    same = torch.allclose(permuted, base[:, :, perm], atol=1e-10)
    assert same == (name != "mlp")


@pytest.mark.parametrize("name", ["gn", "in"])
def test_edge_features_keep_equivariance_and_change_the_output(spread_data, name):
    data = spread_data[3]
    x = torch.cat([data.state, data.action], dim=-1)[:, :5].double()
    perm = torch.tensor([2, 0, 1])
    with_edges = make(name, 3, edge_features=True)
    assert with_edges.edge_features
    with torch.no_grad():
        out, _ = with_edges(x)
        permuted, _ = with_edges(x[:, :, perm])
        zeros = torch.zeros(*x.shape[:-2], 6, 3, dtype=x.dtype)  # 6 edges, no geometry
        blind = (
            with_edges.net(x, edge_attr=zeros)
            if name == "in"
            else with_edges.net(x, None, edge_attr=zeros)
        )
    torch.testing.assert_close(permuted, out[:, :, perm])
    blind_out = blind if name == "in" else blind[0]
    assert not torch.allclose(blind_out, out)  # the geometry of the edges reaches the output


def test_unknown_model():
    with pytest.raises(ValueError, match="the MLP baseline has no edges"):
        model_kwargs("mlp", num_agents=3, in_features=9, out_features=4, edge_features=True)
    with pytest.raises(ValueError, match="unknown model 'cnn'"):
        model_kwargs("cnn", num_agents=3, in_features=9, out_features=4)
    with pytest.raises(ValueError, match=r"unknown model 'cnn' \(allowed: gn, in, mlp\)"):
        Predictor("cnn", {})


def test_embedding_statistics_pool_the_hidden_state_carried_through_each_episode(spread_data):
    data = spread_data[3]
    p = make("gn", 3).float()
    x = torch.cat([data.state, data.action], -1)  # [E, T, N, 9]
    mean, std = embedding_statistics(p, x)
    hidden, seen = None, []  # by hand: from zeros at t = 0, carried through every step
    for t in range(x.shape[1]):
        _, hidden = p.net(x[:, t], hidden)
        seen.append(hidden)
    h = torch.cat([s.reshape(-1, 8) for s in seen])
    torch.testing.assert_close(mean, h.mean(0))
    torch.testing.assert_close(std, ((h - h.mean(0)) ** 2).mean(0).sqrt())
    with pytest.raises(ValueError, match="the 'in' model has no hidden graph"):
        embedding_statistics(make("in", 3), x.double())
