"""docs/graph.md: its example runs, and its symbol map names real attributes."""

from __future__ import annotations

import re
from pathlib import Path

import marl_gn.graph as graph

DOC = Path(__file__).resolve().parents[2] / "docs" / "graph.md"


def test_example_runs() -> None:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert blocks, "docs/graph.md has no python example"
    for code in blocks:
        exec(compile(code, str(DOC), "exec"), {})


def test_symbol_map_points_at_existing_code() -> None:
    names = set(re.findall(r"`((?:GNBlock|GNModule)\.\w+)", DOC.read_text()))
    assert names
    module, block = graph.GNModule(4, 4), graph.GNBlock(4, 4, global_out_features=1)
    for name in names:
        owner, attr = name.split(".")
        assert hasattr(module if owner == "GNModule" else block, attr), name
