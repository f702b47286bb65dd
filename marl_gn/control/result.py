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
    """

    run_dir: Path
    frames: int = 0
    updates: int = 0
    interrupted: bool = False
    final_eval: dict[str, float] = field(default_factory=dict)
    final: dict[str, float] = field(default_factory=dict)
    final_episodes: int = 0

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
        return [*lines, f"metrics: {self.run_dir / METRICS_FILE}"]
