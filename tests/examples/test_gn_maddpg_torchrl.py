"""examples/gn_maddpg_torchrl.py: GN-MADDPG from TorchRL's pieces and marl_gn's modules learns.

The example runs in its tiny mode through its ``main(argv)`` (imported, not in a new process: the
same code as ``python examples/gn_maddpg_torchrl.py --tiny`` without a second torch import).
About 100 updates are too few to move the normalized score reliably, so the check is on the
critic: its TD loss falls well below that of the first update (where Q is the untrained
network's), which fails if the loss's keys, the optimizers or the target networks are wired
wrong.
"""

from __future__ import annotations

import math
import runpy
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "gn_maddpg_torchrl.py"


def test_tiny_run_trains_the_critic_and_prints_the_normalized_score(capsys):
    main = runpy.run_path(str(EXAMPLE))["main"]
    out = main(["--tiny", "--seed", "0"])
    printed = capsys.readouterr().out
    assert printed.count("normalized score") == 3  # untrained, then after 1200 and 2000 frames
    assert all(math.isfinite(v) for v in out.values()), out
    assert out["last_critic_loss"] < out["first_critic_loss"] / 3, out
