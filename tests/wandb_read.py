"""Reading back what an offline W&B run stored, without the network or the W&B server.

An offline run keeps its records in ``RUN_DIR/wandb/offline-run-*/run-<id>.wandb``: a LevelDB-style
log (32 KiB blocks of records with a 7-byte header) of ``wandb_internal_pb2.Record`` protobufs.
:func:`read_offline_run` parses it into the logged history, summary and config and the run's
dashboard labels (name, group, job type, tags), so tests and users can check an offline run before
``wandb sync``. Logged media (``wandb.Video``) appear as dicts with the file's ``path`` under the
offline run's ``files/`` folder (:meth:`OfflineRun.media_file`).
"""

from __future__ import annotations

import json
import logging
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

log = logging.getLogger("marl_gn")

_FILE_HEADER = 7  # ":W&B", magic 0xBEE1, version
_BLOCK = 32 * 1024
_RECORD_HEADER = 7  # crc32 (4), length (2), type (1)
_FULL, _FIRST, _MIDDLE, _LAST = 1, 2, 3, 4


@dataclass
class OfflineRun:
    """What an offline W&B run stored: one dict per ``log`` row, the summary and the config.

    Values logged as nested dicts (media such as ``wandb.Video``, W&B's own ``_wandb`` entries)
    are nested dicts here too: ``row["eval/video"]["path"]``.

    Attributes:
        run_id (str): The W&B run id.
        dir (Path): The offline run's folder (``RUN_DIR/wandb/offline-run-*``).
        history (list[dict]): One dict per logged row, with ``_step``.
        summary (dict): The run summary (last values, then what ``set_summary`` wrote).
        config (dict): The run config (the resolved recipe).
        name (str): Display name of the run.
        project (str): W&B project.
        group (str): Run group of the dashboard.
        job_type (str): Job type (the second grouping).
        tags (list[str]): Tags.
    """

    run_id: str
    dir: Path = field(default_factory=Path)
    history: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    name: str = ""
    project: str = ""
    group: str = ""
    job_type: str = ""
    tags: list[str] = field(default_factory=list)

    def media_file(self, value: dict[str, Any]) -> Path:
        """The stored file of a logged media value (a dict with ``path``, e.g. a video)."""
        return self.dir / "files" / value["path"]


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
        if pos + _RECORD_HEADER + length > len(data):  # a record still being written
            return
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


def _update(target: dict[str, Any], item: Any) -> None:
    """Set ``item`` (a key or a nested key, and a JSON value) in ``target``."""
    *parents, last = [item.key] if item.key else list(item.nested_key)
    for key in parents:
        target = target.setdefault(key, {})
    target[last] = json.loads(item.value_json)


def find_offline_runs(run_dir: str | Path) -> list[Path]:
    """The ``.wandb`` files of the offline W&B runs under a run folder, oldest first."""
    return sorted(Path(run_dir).glob("wandb/offline-run-*/run-*.wandb"))


def _parsed_records(path: Path, wait: float) -> list:
    """The records of a ``.wandb`` file, waiting up to ``wait`` s for its final ``exit`` record.

    W&B's service process writes the file after ``finish()`` returns in the training process, so a
    file read at once can still be incomplete, its last record cut short (read again until the
    deadline, then up to that record); a run that was killed never gets its exit record.
    """
    from google.protobuf.message import DecodeError
    from wandb.proto import wandb_internal_pb2 as pb

    deadline = time.monotonic() + wait
    while True:
        data = path.read_bytes()
        if not data.startswith(b":W&B"):
            raise ValueError(f"{path} is not a W&B run file")
        records = []
        for raw in _records(data):
            record = pb.Record()
            try:
                record.ParseFromString(raw)
            except DecodeError:  # a record the service process has not finished writing
                break
            records.append(record)
        if any(r.WhichOneof("record_type") == "exit" for r in records):
            return records
        if time.monotonic() >= deadline:
            log.warning("%s has no exit record (run still writing, or killed): read as it is", path)
            return records
        time.sleep(0.1)


def read_offline_run(path: str | Path, *, wait: float = 10.0) -> OfflineRun:
    """Parse one offline run's ``.wandb`` file (or a run folder holding exactly one).

    Args:
        path (str or Path): The ``.wandb`` file, or a run folder holding one offline run.
        wait (float, default 10.0): Seconds to wait for W&B to finish writing the file (its
            final ``exit`` record); after that the file is read as it is.
    """
    path = Path(path)
    if path.is_dir():
        runs = find_offline_runs(path)
        if len(runs) != 1:
            raise FileNotFoundError(f"expected one offline W&B run under {path}, found {len(runs)}")
        path = runs[0]
    run = OfflineRun(run_id=path.stem.removeprefix("run-"), dir=path.parent)
    for record in _parsed_records(path, wait):
        kind = record.WhichOneof("record_type")
        if kind == "history":
            row: dict[str, Any] = {}
            for item in record.history.item:
                _update(row, item)
            run.history.append(row)
        elif kind == "summary":
            for item in record.summary.update:
                _update(run.summary, item)
        elif kind in ("config", "run"):
            config = record.config if kind == "config" else record.run.config
            for item in config.update:
                _update(run.config, item)
            if kind == "run":
                r = record.run
                run.name, run.project = r.display_name, r.project
                run.group, run.job_type, run.tags = r.run_group, r.job_type, list(r.tags)
    return run
