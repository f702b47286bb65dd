"""The TensorBoard backend of the metric logger: its event files hold what was logged."""

import pytest
import torch

from marl_gn.config import LoggerConfig
from marl_gn.runs import MetricLogger, read_metrics

event_accumulator = pytest.importorskip(
    "tensorboard.backend.event_processing.event_accumulator",
    reason="tensorboard is not installed (logger.backends: [tensorboard] needs it)",
)

LOGGED = [  # (step, metrics): values exact in float32, as TensorBoard stores them
    (10, {"train/loss": 0.5, "eval/return": -2.25}),
    (20, {"train/loss": 0.125, "time/fps": 100.0}),
    (30, {"train/loss": torch.tensor(0.25), "eval/return": -1}),
]


def _scalars(log_dir) -> dict[str, list[tuple[int, float]]]:
    """Every scalar of the event files under ``log_dir``, ``{tag: [(step, value)]}``."""
    out = {}
    for run in sorted({f.parent for f in log_dir.rglob("events.out.tfevents.*")}):
        acc = event_accumulator.EventAccumulator(str(run), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            out.setdefault(tag, []).extend((e.step, e.value) for e in acc.Scalars(tag))
    return out


def test_tensorboard_holds_every_tag_step_and_value_logged(tmp_path):
    config = LoggerConfig(backends=["tensorboard"], console=False)
    with MetricLogger(tmp_path, config, name="tb") as logger:
        for step, metrics in LOGGED:
            logger.log(metrics, step=step)
    assert _scalars(tmp_path / "tb") == {
        "train/loss": [(10, 0.5), (20, 0.125), (30, 0.25)],
        "eval/return": [(10, -2.25), (30, -1.0)],
        "time/fps": [(20, 100.0)],
    }
    assert _scalars(tmp_path / "tb") == read_metrics(tmp_path)  # the CSV's numbers
