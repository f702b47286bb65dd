"""Reading back what an offline W&B run stored, without the network or the W&B server.

An offline run keeps its records in ``RUN_DIR/wandb/offline-run-*/run-<id>.wandb``: a LevelDB-style
log (32 KiB blocks of records with a 7-byte header) of ``wandb_internal_pb2.Record`` protobufs.
:func:`read_offline_run` parses it into the logged history, summary and config, so tests and
users can check an offline run before ``wandb sync``.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

_FILE_HEADER = 7  # ":W&B", magic 0xBEE1, version
_BLOCK = 32 * 1024
_RECORD_HEADER = 7  # crc32 (4), length (2), type (1)
_FULL, _FIRST, _MIDDLE, _LAST = 1, 2, 3, 4


@dataclass
class OfflineRun:
    """What an offline W&B run stored: one dict per ``log`` row, the summary and the config."""

    run_id: str
    history: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)


def _records(data: bytes):
    pos, pending = _FILE_HEADER, b""
    while pos + _RECORD_HEADER <= len(data):
        room = _BLOCK - (pos % _BLOCK)
        if room < _RECORD_HEADER:  # block trailer padding
            pos += room
            continue
        length, kind = struct.unpack_from("<HB", data, pos + 4)
        if kind == 0 and length == 0:  # zero padding up to the end of the block
            pos += room
            continue
        chunk = data[pos + _RECORD_HEADER : pos + _RECORD_HEADER + length]
        pos += _RECORD_HEADER + length
        if kind == _FULL:
            yield chunk
        elif kind == _FIRST:
            pending = chunk
        elif kind == _MIDDLE:
            pending += chunk
        elif kind == _LAST:
            yield pending + chunk
            pending = b""


def _item_key(item: Any) -> str:
    return item.key or "/".join(item.nested_key)


def find_offline_runs(run_dir: str | Path) -> list[Path]:
    """The ``.wandb`` files of the offline W&B runs under a run folder, oldest first."""
    return sorted(Path(run_dir).glob("wandb/offline-run-*/run-*.wandb"))


def read_offline_run(path: str | Path) -> OfflineRun:
    """Parse one offline run's ``.wandb`` file (or a run folder holding exactly one)."""
    from wandb.proto import wandb_internal_pb2 as pb

    path = Path(path)
    if path.is_dir():
        runs = find_offline_runs(path)
        if len(runs) != 1:
            raise FileNotFoundError(f"expected one offline W&B run under {path}, found {len(runs)}")
        path = runs[0]
    data = path.read_bytes()
    if not data.startswith(b":W&B"):
        raise ValueError(f"{path} is not a W&B run file")
    run = OfflineRun(run_id=path.stem.removeprefix("run-"))
    for raw in _records(data):
        record = pb.Record()
        record.ParseFromString(raw)
        kind = record.WhichOneof("record_type")
        if kind == "history":
            run.history.append(
                {_item_key(i): json.loads(i.value_json) for i in record.history.item}
            )
        elif kind == "summary":
            for item in record.summary.update:
                run.summary[_item_key(item)] = json.loads(item.value_json)
        elif kind in ("config", "run"):
            config = record.config if kind == "config" else record.run.config
            for item in config.update:
                run.config[_item_key(item)] = json.loads(item.value_json)
    return run
