"""The prediction report's error table reads back as it was written."""

import csv

import torch

from marl_gn.prediction.report import error_rows, read_error_rows


def test_error_rows_read_back_from_errors_csv(tmp_path):
    errors = {
        "gn": {"recursive_position_mse": torch.arange(1.0, 21.0), "one_step_mse": 0.5},
        "constant_state": {"recursive_position_mse": torch.full((20,), 2.0)},
    }
    rows = error_rows(errors, horizon=20)
    with (tmp_path / "errors.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    back = read_error_rows(tmp_path)
    assert back == rows
    assert back[0] == {"model": "gn", "protocol": "recursive", "h1": 1.0, "h5": 5.0, "h20": 20.0}
