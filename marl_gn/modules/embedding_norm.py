"""A fixed map on the GN embedding E before the actors and critics read it.

A GN module trained on prediction hands the control layer its hidden node state, the output of
the GN block's node update (a Linear layer, no activation): nothing holds it at the scale of the
observations the same networks read. :class:`EmbeddingNorm` puts it there, one of two ways
(``control.embedding.normalize``):

- ``checkpoint``: standardize each of the ``H`` numbers with the mean and standard deviation that
  ``marl-gn predict`` stored in the predictor checkpoint (computed over its training data,
  :func:`marl_gn.prediction.models.embedding_statistics`), a fixed affine map
  :math:`\\hat E_{i,k} = (E_{i,k} - \\mu_k) / \\sigma_k`;
- ``layernorm``: each agent's ``E_i`` over its ``H`` numbers, without elementwise affine
  parameters, :math:`\\hat E_i = (E_i - \\bar E_i) / \\sqrt{\\operatorname{var}(E_i) +
  \\epsilon}`.

Only what the networks read is mapped: the hidden graph the GN module carries to ``t + 1``
stays its own (:class:`~marl_gn.modules.GNEmbedding` normalizes ``(group, "embedding")``, never
``("next", group, "gn_hidden")``). The module holds no parameters and no buffers, so a learner's
``state_dict`` and TorchRL's parameter TensorDicts are the same with it and without it.

Example:
    >>> import torch
    >>> mean, std = torch.tensor([1.0, -2.0]), torch.tensor([2.0, 4.0])
    >>> norm = EmbeddingNorm("checkpoint", 2, mean=mean, std=std)
    >>> norm(torch.tensor([[3.0, 2.0]]))
    tensor([[1., 1.]])
    >>> EmbeddingNorm("layernorm", 2)(torch.tensor([[3.0, 1.0]]))
    tensor([[ 1.0000, -1.0000]])
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

EMBEDDING_NORMS = ("none", "checkpoint", "layernorm")
"""``control.embedding.normalize``: ``none`` (E as the GN module gives it), ``checkpoint``,
``layernorm``."""


class EmbeddingNorm(nn.Module):
    """Standardize ``E`` with stored statistics (``checkpoint``) or per agent (``layernorm``).

    Args:
        kind (str): ``"checkpoint"`` or ``"layernorm"`` (``"none"`` is no module at all).
        hidden_size (int): ``H``, the size of ``E_i``.
        mean (Tensor | None): ``[H]``, for ``checkpoint``.
        std (Tensor | None): ``[H]``, positive, for ``checkpoint``.
        eps (float, default 1e-5): ``layernorm``'s epsilon (``torch.nn.LayerNorm``'s).

    The statistics are plain tensors, not buffers (as :class:`~marl_gn.modules.TanhBounds`'
    bounds): they follow the module (``.to``) and, where it was not moved, the input's device.

    Shapes:
        - input and output: ``[*B, N, H]``
    """

    def __init__(
        self,
        kind: str,
        hidden_size: int,
        *,
        mean: Tensor | None = None,
        std: Tensor | None = None,
        eps: float = 1e-5,
    ) -> None:
        super().__init__()
        if kind not in EMBEDDING_NORMS[1:]:
            raise ValueError(
                f"embedding.normalize: EmbeddingNorm is {EMBEDDING_NORMS[1:]}, got {kind!r}"
            )
        if kind == "checkpoint":
            for name, value in (("mean", mean), ("std", std)):
                if value is None or tuple(value.shape) != (hidden_size,):
                    shape = None if value is None else list(value.shape)
                    raise ValueError(
                        f"embedding.normalize: checkpoint needs {name} of shape [{hidden_size}], "
                        f"got {shape}"
                    )
            if not bool((std > 0).all()):
                raise ValueError(f"embedding.normalize: std must be positive, got {std.tolist()}")
            mean, std = mean.detach().clone().float(), std.detach().clone().float()
        self.kind, self.hidden_size, self.eps = kind, hidden_size, eps
        self.mean, self.std = mean, std

    def _apply(self, fn, recurse: bool = True):
        if self.mean is not None:
            self.mean, self.std = fn(self.mean), fn(self.std)
        return super()._apply(fn, recurse)

    def forward(self, x: Tensor) -> Tensor:
        if self.kind == "layernorm":
            return torch.nn.functional.layer_norm(x, (self.hidden_size,), eps=self.eps)
        if self.mean.device != x.device:  # e.g. a TorchRL loss moved, not this module
            self.mean, self.std = self.mean.to(x.device), self.std.to(x.device)
        return (x - self.mean) / self.std

    def extra_repr(self) -> str:
        return f"{self.kind!r}, hidden_size={self.hidden_size}"
