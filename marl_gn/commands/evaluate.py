"""``marl-gn evaluate RUN_DIR [--episodes K] [--num-agents N]``: evaluate a trained policy.

Loads the run's recipe and checkpoint, runs the deterministic policy for K episodes on the fixed
evaluation seeds and prints the mean per-agent return, the task metrics and (simple_spread) the
normalized score. ``--num-agents`` evaluates at another N a policy whose parameters and inputs do
not depend on N: ``control.share_params: true`` and ``control.policy_obs: local`` (a fixed-size
local observation) or ``entity`` (the encoding of the agent's scene), with the GN embedding E_i
for ``gn_maddpg``. A policy on MPE's o_i, which
grows with N, is refused with a message that says why.

The episodes run in chunks of at most 1000 side by side (:class:`~marl_gn.control.Evaluator`),
with a progress bar on stderr when there is more than one (``--no-progress`` hides it), so any
``--episodes`` fits in memory; an evaluation whose chunk cannot fit (``--num-agents 100000``) is
refused before the checkpoint is read, with the estimate and the memory available.

``--video [PATH]`` also records ``--video-episodes`` episodes (default 1) of the deterministic
policy on one environment from the first evaluation starts, headless, and writes them one after
the other to PATH (``.gif``, or ``.mp4`` with the ``imageio-ffmpeg`` package) at ``--fps`` frames
per second (default 10, real time); without PATH it writes ``RUN_DIR/videos/eval.gif``. The
video's path is printed after the metrics.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from marl_gn.config import RecipeError

NAME = "evaluate"
HELP = "evaluate the policy of a training run (K episodes, optionally at another N)"

DEFAULT_VIDEO = "eval.gif"  # in RUN_DIR/videos/


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", metavar="RUN_DIR", help="folder of a `marl-gn train` run")
    parser.add_argument("--episodes", type=int, default=None, help="episodes K (default: recipe)")
    parser.add_argument(
        "--num-agents", type=int, default=None, help="number of agents N (default: as trained)"
    )
    parser.add_argument(
        "--video",
        nargs="?",
        const="",
        default=None,
        metavar="PATH",
        help="also write a video of evaluation episodes, .gif or .mp4 "
        "(default PATH: RUN_DIR/videos/eval.gif)",
    )
    parser.add_argument(
        "--video-episodes", type=int, default=None, help="episodes in the video (default: 1)"
    )
    parser.add_argument(
        "--fps", type=float, default=None, help="video frames per second (default: 10)"
    )
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def run(args: argparse.Namespace) -> int:
    from marl_gn.control import CHECKPOINT_FILE, Evaluator, load_checkpoint
    from marl_gn.control.memory import check_evaluation_memory
    from marl_gn.control.policy import load_learner, run_recipe

    run_dir = Path(args.run_dir)
    if not (run_dir / CHECKPOINT_FILE).is_file():
        raise RecipeError(_no_checkpoint(run_dir), source="marl-gn evaluate")
    for name, value in (("--episodes", args.episodes), ("--num-agents", args.num_agents)):
        if value is not None and value < 1:
            raise RecipeError(f"must be at least 1, got {value}", source=name)
    video = video_path(args, run_dir)
    cfg = run_recipe(run_dir)  # a pretrained embedding: the run's own RUN_DIR/pretrain checkpoint
    names = {"episodes": "--episodes", "num_agents": "--num-agents"}
    check_evaluation_memory(
        cfg, num_agents=args.num_agents, episodes=args.episodes, networks=True, settings=names
    )
    state = load_checkpoint(run_dir / CHECKPOINT_FILE)
    algo = load_learner(cfg, state, args.num_agents)
    hidden = algo.embedding.hidden_size if algo.embedding is not None else None
    evaluator = Evaluator(
        cfg,
        hidden_size=hidden,
        num_agents=args.num_agents,
        episodes=args.episodes,
        progress=not args.no_progress,
    )
    results = evaluator.evaluate(algo.policy)
    n = args.num_agents or cfg.env.num_agents
    print(f"run: {run_dir}  frames: {state['counters']['frames']}  agents: {n}")
    print(f"episodes: {evaluator.episodes}  seed: {evaluator.seed}")
    for name, value in results.items():
        print(f"{name}: {value:.4f}")
    if video is not None:
        from marl_gn.control import EpisodeRecorder
        from marl_gn.runs.video import DEFAULT_FPS, write_video

        recorder = EpisodeRecorder(
            cfg, hidden_size=hidden, num_agents=args.num_agents, episodes=args.video_episodes or 1
        )
        path = write_video(recorder.record(algo.policy), video, fps=args.fps or DEFAULT_FPS)
        print(f"video: {path}")
    return 0


def _no_checkpoint(run_dir: Path) -> str:
    """Why ``run_dir`` holds no checkpoint to evaluate, and what to give instead."""
    from marl_gn.control import CHECKPOINT_FILE
    from marl_gn.runs.run_dir import PREDICTOR_FILE, RECIPE_FILE

    if (run_dir / PREDICTOR_FILE).is_file():
        return (
            f"no checkpoint in {run_dir}: it is a run of `marl-gn predict` ({PREDICTOR_FILE}); "
            "evaluate takes the folder of a `marl-gn train` run"
        )
    if (run_dir / RECIPE_FILE).is_file():
        return (
            f"no checkpoint in {run_dir}: the run has not written {CHECKPOINT_FILE} (it stopped, "
            "or is still training, before its first one at control.checkpoint.every_frames); "
            "evaluate it once it has one"
        )
    return (
        f"no checkpoint in {run_dir} (no run there); give the folder of a `marl-gn train` run, "
        f"which holds {RECIPE_FILE} and {CHECKPOINT_FILE}"
    )


def video_path(args: argparse.Namespace, run_dir: Path) -> Path | None:
    """Where ``--video`` writes (``None`` without it), checked before any work is done.

    Raises:
        RecipeError: A suffix other than ``.gif``/``.mp4``, ``.mp4`` without ``imageio-ffmpeg``,
            ``--video-episodes`` below 1, ``--fps`` not positive, or either without ``--video``.
    """
    from marl_gn.runs.run_dir import VIDEO_DIR
    from marl_gn.runs.video import check_video_path

    if args.video is None:
        for name, value in (("--video-episodes", args.video_episodes), ("--fps", args.fps)):
            if value is not None:
                raise RecipeError("needs --video", source=name)
        return None
    if args.video_episodes is not None and args.video_episodes < 1:
        raise RecipeError(
            f"must be at least 1, got {args.video_episodes}", source="--video-episodes"
        )
    if args.fps is not None and not args.fps > 0:
        raise RecipeError(f"must be positive, got {args.fps}", source="--fps")
    path = Path(args.video) if args.video else run_dir / VIDEO_DIR / DEFAULT_VIDEO
    try:
        return check_video_path(path)
    except (ValueError, ImportError) as err:
        raise RecipeError(str(err), source="--video") from None
