"""The GN module behind the embedding: new, or loaded from a predictor checkpoint."""

import pytest
import torch

from marl_gn.graph import GNModule
from marl_gn.graph.checkpoint import save_predictor
from marl_gn.modules import build_gn_model


@pytest.mark.parametrize("mode", ["frozen", "finetune"])
def test_loads_a_predictor_checkpoint(tmp_path, mode):
    kwargs = {"in_features": 4, "out_features": 4, "hidden_size": 6}
    saved = GNModule(**kwargs)
    path = save_predictor(tmp_path / "gn.pt", saved, model_name="gn", model_kwargs=kwargs)
    model = build_gn_model(mode, checkpoint=path)
    x = torch.randn(3, 3, 4)
    assert torch.equal(model(x)[1], saved(x)[1])
    trainable = [p.requires_grad for p in model.parameters()]
    assert all(trainable) if mode == "finetune" else not any(trainable)


def test_checkpoint_of_another_model_or_missing_is_an_error(tmp_path):
    from marl_gn.graph import MLPModel

    kwargs = {"num_nodes": 3, "in_features": 4, "out_features": 4}
    path = save_predictor(
        tmp_path / "mlp.pt", MLPModel(**kwargs), model_name="mlp", model_kwargs=kwargs
    )
    with pytest.raises(ValueError, match="holds a 'mlp' model"):
        build_gn_model("frozen", checkpoint=path)
    with pytest.raises(ValueError, match="needs a predictor checkpoint"):
        build_gn_model("finetune")
    with pytest.raises(ValueError, match="unknown mode 'fixed'"):
        build_gn_model("fixed")


def test_load_gn_model_gives_the_checkpoints_metadata(tmp_path):
    from marl_gn.modules import load_gn_model

    kwargs = {"in_features": 9, "out_features": 4}
    saved = GNModule(**kwargs)
    meta = {"target": "state", "scale": [1.0, 2.0, 3.0, 4.0]}
    path = save_predictor(
        tmp_path / "gn.pt", saved, model_name="gn", model_kwargs=kwargs, meta=meta
    )
    model, info = load_gn_model(path, mode="finetune")
    assert info["meta"] == meta and all(p.requires_grad for p in model.parameters())
    with pytest.raises(ValueError, match="'joint' does not load a checkpoint"):
        load_gn_model(path, mode="joint")
