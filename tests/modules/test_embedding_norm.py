"""The fixed map of the GN embedding: stored statistics or a parameter-free LayerNorm."""

import pytest
import torch

from marl_gn.modules import EmbeddingNorm


def test_checkpoint_standardizes_each_dimension_with_the_stored_statistics():
    mean, std = torch.tensor([1.0, -2.0, 0.5]), torch.tensor([2.0, 4.0, 0.25])
    norm = EmbeddingNorm("checkpoint", 3, mean=mean, std=std)
    e = torch.tensor([[[3.0, 2.0, 0.0], [1.0, -6.0, 1.0]]])  # [B=1, N=2, H=3]
    expected = torch.tensor([[[1.0, 1.0, -2.0], [0.0, -1.0, 2.0]]])
    assert torch.equal(norm(e), expected)
    mean[0] = 100.0  # the module holds its own copy: a fixed map
    assert torch.equal(norm(e), expected)


def test_layernorm_standardizes_each_agent_over_its_numbers_without_affine():
    norm = EmbeddingNorm("layernorm", 4)
    e = torch.tensor([[1.0, 2.0, 3.0, 6.0], [0.0, 0.0, 0.0, 4.0]])
    mu = e.mean(-1, keepdim=True)
    var = ((e - mu) ** 2).mean(-1, keepdim=True)  # biased, as LayerNorm's
    torch.testing.assert_close(norm(e), (e - mu) / torch.sqrt(var + 1e-5))


@pytest.mark.parametrize("kind", ["checkpoint", "layernorm"])
def test_the_map_has_no_parameters_or_buffers_and_follows_the_dtype(kind):
    stats = {"mean": torch.zeros(2), "std": torch.ones(2)} if kind == "checkpoint" else {}
    norm = EmbeddingNorm(kind, 2, **stats)
    assert not list(norm.parameters()) and not list(norm.buffers()) and not norm.state_dict()
    assert norm.double()(torch.ones(1, 2, dtype=torch.float64)).dtype == torch.float64


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("none", 2), "EmbeddingNorm is"),
        (("checkpoint", 2), r"needs mean of shape \[2\], got None"),
        (("checkpoint", 2, torch.zeros(3), torch.ones(3)), r"mean of shape \[2\], got \[3\]"),
        (("checkpoint", 2, torch.zeros(2), torch.tensor([1.0, 0.0])), "std must be positive"),
    ],
)
def test_bad_arguments_name_the_setting(args, match):
    kind, size, *stats = args
    kwargs = dict(zip(("mean", "std"), stats, strict=True)) if stats else {}
    with pytest.raises(ValueError, match=f"embedding.normalize: .*{match}"):
        EmbeddingNorm(kind, size, **kwargs)
