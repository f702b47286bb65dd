"""What a call to :func:`~marl_gn.control.trainer.train` did, and what ``marl-gn train`` prints."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from marl_gn.runs.run_dir import METRICS_FILE


@dataclass
class TrainResult:
    """What a call to :func:`~marl_gn.control.trainer.train` did.

    Attributes:
        run_dir (Path): The run folder.
        frames (int): Frames collected in all (resumed runs included).
        updates (int): Gradient updates in all.
        interrupted (bool): Stopped by SIGINT/SIGTERM after writing a checkpoint.
        final_eval (dict[str, float]): The last evaluation.
        final (dict[str, float]): The final evaluation (``final/...``, on
            ``control.eval.final_episodes`` episodes); empty when off or interrupted.
        final_episodes (int): Its number of episodes.
        elapsed_s (float): Wall-clock seconds in all (resumed runs included).
        time_split (dict[str, float]): The seconds of each part of the run
            (:data:`~marl_gn.control.training.TIME_SPLIT`), resumed runs included.
    """

    run_dir: Path
    frames: int = 0
    updates: int = 0
    interrupted: bool = False
    final_eval: dict[str, float] = field(default_factory=dict)
    final: dict[str, float] = field(default_factory=dict)
    final_episodes: int = 0
    elapsed_s: float = 0.0
    time_split: dict[str, float] = field(default_factory=dict)

    def report(self) -> list[str]:
        """What ``marl-gn train`` prints at the end: counters, evaluations, the files."""
        line = f"frames {self.frames}, updates {self.updates}"
        if "eval/return" in self.final_eval:
            line += f", eval return {self.final_eval['eval/return']:.2f}"
        if (score := self.final_eval.get("eval/normalized_score")) is not None:
            line += f", normalized score {score:.2f}"
        lines = [line]
        if "final/return" in self.final:
            last = f"final evaluation ({self.final_episodes} episodes): return "
            last += f"{self.final['final/return']:.2f}"
            if (score := self.final.get("final/normalized_score")) is not None:
                last += f", normalized score {score:.2f}"
            lines.append(last)
        if self.time_split:
            lines.append(self.time_line())
        return [*lines, f"metrics: {self.run_dir / METRICS_FILE}"]

    def time_line(self) -> str:
        """Where the time went, e.g. ``time 412 s: collection 141 s (34%), updates ...``.

        Example:
            >>> r = TrainResult(Path("r"), elapsed_s=100.0, time_split={"collect_s": 30.0,
            ...     "update_s": 50.0, "eval_s": 9.0, "checkpoint_s": 1.0})
            >>> r.time_line()  # doctest: +ELLIPSIS
            'time 100 s: collection 30 s (30%), updates 50 s (50%), ..., other 10 s (10%)'
        """
        names = {"collect_s": "collection", "update_s": "updates", "eval_s": "evaluation"}
        names["checkpoint_s"] = "checkpoints"
        total = max(self.elapsed_s, 1e-9)
        parts = [(names.get(k, k), v) for k, v in self.time_split.items()]
        parts.append(("other", max(self.elapsed_s - sum(self.time_split.values()), 0.0)))
        shown = ", ".join(f"{name} {v:.0f} s ({100 * v / total:.0f}%)" for name, v in parts)
        return f"time {self.elapsed_s:.0f} s: {shown}"
