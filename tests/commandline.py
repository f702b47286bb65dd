"""The ``marl-gn`` command line of this environment, for tests that run the real command."""

import sys
from pathlib import Path

SCRIPT = Path(sys.executable).with_name("marl-gn")
COMMAND = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "marl_gn.cli"]
