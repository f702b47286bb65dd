import pytest
import torch

from marl_gn.errors import FileFormatError
from marl_gn.graph import GNModule
from marl_gn.graph.checkpoint import GRAPH_MODELS, build_model, load_predictor, save_predictor


def test_round_trip_rebuilds_the_same_model(tmp_path):
    kwargs = {"in_features": 4, "out_features": 5, "hidden_size": 6, "hidden_features": 6}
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
    with pytest.raises(
        ValueError,
        match=r"x.pt: is not a marl_gn predictor checkpoint \(format marl_gn.predictor/1; "
        r"this file: None\)",
    ):
        load_predictor(tmp_path / "x.pt")


def test_every_model_class_rebuilds_by_name():
    kwargs = {
        "gn": {"in_features": 4, "out_features": 2},
        "in": {"in_features": 4, "out_features": 2},
        "mlp": {"num_nodes": 3, "in_features": 4, "out_features": 2},
    }
    for name, cls in GRAPH_MODELS.items():
        assert isinstance(build_model(name, kwargs[name]), cls)
    with pytest.raises(ValueError, match=r"unknown model 'cnn' \(allowed: gn, in, mlp\)"):
        build_model("cnn", {})


@pytest.mark.parametrize("content", [b"", b"\x00\x01random bytes" * 10, b"PK\x03\x04truncated"])
def test_an_unreadable_file_is_a_value_error_naming_it(tmp_path, content):
    path = tmp_path / "predictor.pt"
    path.write_bytes(content)
    with pytest.raises(
        FileFormatError, match=r"predictor.pt: is (empty, )?not a marl_gn predictor"
    ):
        load_predictor(path)
    assert issubclass(FileFormatError, ValueError)


def test_a_missing_file_or_weights_of_another_shape_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nothing.pt: no such file \(a marl_gn predictor"):
        load_predictor(tmp_path / "nothing.pt")
    kwargs = {"in_features": 4, "out_features": 2}
    path = save_predictor(
        tmp_path / "p.pt", GNModule(**kwargs), model_name="gn", model_kwargs=kwargs
    )
    payload = torch.load(path, weights_only=True)
    payload["model_kwargs"]["in_features"] = (
        9  # weights of a 4-input model, kwargs of a 9-input one
    )
    torch.save(payload, path)
    with pytest.raises(FileFormatError, match=r"p.pt: does not hold a usable model \(Error"):
        load_predictor(path)
