"""The next-state models: interface, the scale of their loss, checkpoints of marl-gn predict."""

import pytest
import torch

from marl_gn.errors import FileFormatError
from marl_gn.graph.checkpoint import save_predictor
from marl_gn.modules import DynamicsModel, Predictor, model_kwargs


@pytest.mark.parametrize("name", ["gn", "in", "mlp"])
def test_a_new_model_takes_its_scale_from_the_first_batch(name):
    model = DynamicsModel.new(name, num_agents=3, action_dim=5)
    state, action = torch.randn(64, 3, 4), torch.rand(64, 3, 5)
    nxt = state + torch.randn(64, 3, 4) * torch.tensor([0.5, 0.5, 0.05, 0.05])
    assert not bool(model.scale_known)
    model.loss(state, action, nxt)
    expected = (nxt - state).reshape(-1, 4).std(dim=0)
    torch.testing.assert_close(model.scale, expected)
    model.loss(state, action, state)  # a second batch keeps it
    torch.testing.assert_close(model.scale, expected)
    assert model(state, action).shape == state.shape


def test_a_predict_checkpoint_loads_as_the_same_model(tmp_path):
    kwargs = model_kwargs("in", num_agents=3, in_features=9, out_features=4)
    predictor = Predictor("in", kwargs)
    meta = {"target": "state", "scale": [0.1, 0.2, 0.01, 0.02]}
    path = save_predictor(
        tmp_path / "p.pt", predictor.net, model_name="in", model_kwargs=kwargs, meta=meta
    )
    model, info = DynamicsModel.from_checkpoint(path)
    state, action = torch.randn(5, 3, 4), torch.rand(5, 3, 5)
    out, _ = predictor(torch.cat([state, action], -1))
    torch.testing.assert_close(model(state, action), state + out * torch.tensor(meta["scale"]))
    assert info["model_name"] == "in" and bool(model.scale_known)


def test_an_action_predictor_is_not_a_dynamics_model(tmp_path):
    kwargs = model_kwargs("gn", num_agents=3, in_features=4, out_features=5)
    net = Predictor("gn", kwargs).net
    path = save_predictor(
        tmp_path / "a.pt", net, model_name="gn", model_kwargs=kwargs, meta={"target": "action"}
    )
    with pytest.raises(FileFormatError, match="not a next-state model"):
        DynamicsModel.from_checkpoint(path)
    with pytest.raises(ValueError, match="predicts the 4 numbers"):
        DynamicsModel(Predictor("gn", kwargs))
