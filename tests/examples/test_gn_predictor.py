"""examples/gn_predictor.py: the GN next-state predictor learns in a plain PyTorch loop.

The example runs in its tiny mode through its ``main(argv)`` (imported: the same code as
``python examples/gn_predictor.py --tiny`` without a second torch import). The one-step error
is measured on held-out episodes in units of each state change's spread, so an untrained model
is near 1 and one that learns nothing stays there.
"""

from __future__ import annotations

import math
import runpy
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "gn_predictor.py"


def test_tiny_run_lowers_the_held_out_one_step_error(capsys):
    main = runpy.run_path(str(EXAMPLE))["main"]
    out = main(["--tiny", "--seed", "0"])
    printed = capsys.readouterr().out
    assert "held-out one-step error" in printed and "rollout step" in printed
    assert all(math.isfinite(v) for v in out.values()), out
    assert out["initial_error"] > 0.8  # in units of the spread: an untrained model is near 1
    assert out["final_error"] < 0.75 * out["initial_error"], out
