import pytest
import torch

from marl_gn.graph import GNModule
from marl_gn.prediction.checkpoint import atomic_save, load_predictor, save_predictor
from marl_gn.prediction.models import model_kwargs


def test_round_trip_rebuilds_the_same_model(tmp_path):
    kwargs = model_kwargs("gn", num_agents=3, in_features=4, out_features=5, hidden_size=6)
    torch.manual_seed(0)
    model = GNModule(**kwargs)
    path = save_predictor(
        tmp_path / "p.pt", model, model_name="gn", model_kwargs=kwargs, meta={"n": 3}
    )
    loaded, info = load_predictor(path)
    assert isinstance(loaded, GNModule) and not loaded.training
    assert info == {"model_name": "gn", "model_kwargs": kwargs, "meta": {"n": 3}}
    x = torch.randn(2, 3, 4)
    out, hidden = model(x)
    out2, hidden2 = loaded(x)
    assert torch.equal(out, out2) and torch.equal(hidden, hidden2)
    assert torch.load(path, weights_only=True)["format"] == "marl_gn.predictor/1"


def test_not_a_predictor(tmp_path):
    torch.save({"a": torch.ones(1)}, tmp_path / "x.pt")
    with pytest.raises(ValueError, match="is not a marl_gn predictor checkpoint"):
        load_predictor(tmp_path / "x.pt")


def test_atomic_save_leaves_the_old_file_when_writing_fails(tmp_path):
    path = atomic_save({"v": torch.ones(1)}, tmp_path / "c.pt")

    class Boom:
        def __reduce__(self):
            raise RuntimeError("killed while writing")

    with pytest.raises(RuntimeError, match="killed while writing"):
        atomic_save({"v": Boom()}, path)
    assert torch.equal(torch.load(path, weights_only=True)["v"], torch.ones(1))
    assert [p.name for p in tmp_path.iterdir()] == ["c.pt"]
