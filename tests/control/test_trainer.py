"""The training loop: exact resume, Ctrl-C, NaN stop, checkpoints that load with weights_only."""

import os
import signal

import pytest
import torch

from marl_gn.analysis.diagnostics import PANELS, panel_metrics
from marl_gn.analysis.grouping import Run
from marl_gn.config import RecipeError
from marl_gn.control import trainer
from marl_gn.control.checkpoint import CHECKPOINT_FILE, load_checkpoint
from marl_gn.control.trainer import NonFiniteLossError, train
from marl_gn.runs import read_metrics


def _learning_curves(run_dir):
    """Every logged metric except wall-clock ones."""
    return {k: v for k, v in read_metrics(run_dir).items() if not k.startswith("time/")}


class _Crash(Exception):
    pass


TECHNIQUES = [
    "control.n_step=3",
    "control.network.layer_norm=true",
    "control.share_params=true",
    "control.agent_id=true",
    "control.lr_schedule=cosine",
    "control.adam_eps=0.0001",
    "control.reward_scale=0.5",
]
"""n-step returns, LayerNorm, agent ids, a learning-rate schedule, Adam's epsilon, reward scale."""
EXPANSION = [
    "env.backend=torch",
    "control.model.kind=gn",
    "control.model.horizon=2",
    "control.model.warmup_updates=2",
    "control.reward_scale=0.5",
]
"""A GN dynamics model trained online (warm-up first) and value expansion of the targets."""


def _check_final_evaluation_and_diagnostics(result, run_dir, algorithm):
    """A run of the tiny schedule (logs every 50 frames, updates from 100 on, evaluates at 100,
    200 and 300) with ``control.eval.final_episodes=4``."""
    metrics = read_metrics(run_dir)
    final = {k: v for k, v in metrics.items() if k.startswith("final/")}
    assert all(v == [(300, result.final[k])] for k, v in final.items()) and result.final
    assert result.final_episodes == 4 and "final/normalized_score" in result.final
    assert "final evaluation (4 episodes): return" in result.report()[1]
    logged = [50, 100, 150, 200, 250, 300]
    assert [s for s, _ in metrics["train/agents/exploration_scale"]] == logged
    for name in ("action_saturation", "actor_grad_norm", "critic_grad_norm", "q", "td_error"):
        assert [s for s, _ in metrics[f"train/agents/{name}"]] == logged[1:], name
    assert ("train/embedding/grad_norm" in metrics) == (algorithm == "gn_maddpg")
    assert [s for s, _ in metrics["eval/agents/q_minus_return"]] == [100, 200, 300]
    run = Run(run_dir, None, metrics, "train")
    for title, patterns, _ in PANELS:  # every panel of `marl-gn plot --diagnostics` has lines
        assert panel_metrics([run], patterns), title


@pytest.mark.parametrize(
    ("algorithm", "techniques"),
    [("maddpg", []), ("gn_maddpg", []), ("gn_maddpg", TECHNIQUES), ("maddpg", EXPANSION)],
    ids=["maddpg", "gn_maddpg", "gn_maddpg_techniques", "maddpg_expansion"],
)
def test_killed_and_resumed_run_gives_the_same_metrics(tiny, tmp_path, algorithm, techniques):
    cfg = tiny(
        f"control.algorithm={algorithm}",
        "deterministic=true",
        "control.eval.final_episodes=4",
        *techniques,
    )
    whole = train(cfg, tmp_path / "whole")
    _check_final_evaluation_and_diagnostics(whole, tmp_path / "whole", algorithm)

    def crash(frames):
        if frames == 250:  # after the checkpoint at 200 and a logged batch it does not cover
            raise _Crash

    with pytest.raises(_Crash):
        train(cfg, tmp_path / "resumed", on_batch=crash)
    assert load_checkpoint(tmp_path / "resumed" / CHECKPOINT_FILE)["counters"]["frames"] == 200
    resumed = train(cfg, tmp_path / "resumed", resume=True)
    assert (resumed.frames, resumed.updates) == (whole.frames, whole.updates) == (300, 5)
    assert _learning_curves(tmp_path / "resumed") == _learning_curves(tmp_path / "whole")
    assert resumed.final_eval == whole.final_eval
    if techniques == EXPANSION:  # the model's loss and errors, every logged update
        metrics = read_metrics(tmp_path / "resumed")
        for name, first in (("loss", 100), ("grad_norm", 100), ("position_error_2", 50)):
            assert next(s for s, _ in metrics[f"train/model/{name}"]) == first, name
            assert [s for s, _ in metrics[f"train/model/{name}"]][-1] == 300, name
    elif techniques:  # the schedule went on through the resume, to its end after the last update
        assert read_metrics(tmp_path / "resumed")["train/lr_actor"][-1] == (300, 0.01 * 0.1)
    assert resumed.final == whole.final


def test_the_run_counts_where_its_time_goes(tiny, tmp_path, monkeypatch):
    """Each part's known delay lands in its own counter (time/split/...), the counters only
    grow, they add up to at most the elapsed time, a resume goes on from the saved ones, and
    marl-gn train's report prints the split."""
    import time

    from marl_gn.control.evaluation import Evaluator
    from marl_gn.control.training import Training

    delay = 0.05
    for owner, name in ((trainer, "update_step"), (Evaluator, "evaluate"), (Training, "save")):
        real = getattr(owner, name)

        def slow(*args, _real=real, **kwargs):
            time.sleep(delay)
            return _real(*args, **kwargs)

        monkeypatch.setattr(owner, name, slow)
    cfg = tiny("control.eval.final_episodes=0")
    result = train(cfg, tmp_path)
    split = result.time_split
    assert split["update_s"] >= delay * result.updates
    assert split["eval_s"] >= delay * 3 and split["checkpoint_s"] >= delay * 3  # 100, 200, 300
    assert split["collect_s"] > 0 and sum(split.values()) <= result.elapsed_s
    metrics = read_metrics(tmp_path)
    for part in split:
        values = [v for _, v in metrics[f"time/split/{part}"]]
        assert values == sorted(values), part
    assert result.time_line().startswith(f"time {result.elapsed_s:.0f} s: collection ")
    assert result.time_line() in result.report()
    saved = load_checkpoint(tmp_path / CHECKPOINT_FILE)["counters"]
    assert saved["checkpoint_s"] >= 2 * delay  # the last save counts itself after writing
    longer = train(
        tiny("control.eval.final_episodes=0", "control.total_frames=400"), tmp_path, resume=True
    )
    assert all(longer.time_split[p] >= saved[p] for p in split)
    assert longer.time_split["update_s"] >= split["update_s"]


def test_sigint_writes_a_checkpoint_and_stops_cleanly(tiny, tmp_path):
    cfg = tiny("control.eval.final_episodes=4")

    def interrupt(frames):
        if frames == 150:
            os.kill(os.getpid(), signal.SIGINT)

    before = signal.getsignal(signal.SIGINT)  # SIG_IGN when started in the background (CI, nohup)
    result = train(cfg, tmp_path, on_batch=interrupt)
    assert result.interrupted and result.frames == 150
    assert signal.getsignal(signal.SIGINT) is before
    assert load_checkpoint(tmp_path / CHECKPOINT_FILE)["counters"]["frames"] == 150
    assert result.final == {}  # no final evaluation after an interrupt
    assert not any(k.startswith("final/") for k in read_metrics(tmp_path))
    resumed = train(cfg, tmp_path, resume=True)
    assert resumed.frames == 300 and "final/return" in resumed.final


def test_nan_loss_stops_the_run_and_keeps_the_last_good_checkpoint(tiny, tmp_path, monkeypatch):
    real = trainer.update_step
    calls = []

    def poisoned(algo, optimizers, batch, **kwargs):
        calls.append(1)
        if len(calls) > 2:  # updates at 100 and 150 frames are fine, the one at 200 is not
            batch.get(("next", "agents", "reward"))[:] = float("inf")
        return real(algo, optimizers, batch, **kwargs)

    monkeypatch.setattr(trainer, "update_step", poisoned)
    with pytest.raises(NonFiniteLossError, match="non-finite loss"):
        train(tiny(), tmp_path)
    assert load_checkpoint(tmp_path / CHECKPOINT_FILE)["counters"]["frames"] == 100


@pytest.mark.parametrize("prioritized", [False, True])
def test_checkpoint_loads_with_weights_only_and_holds_everything(tiny, tmp_path, prioritized):
    cfg = tiny(f"control.replay.prioritized={str(prioritized).lower()}", "control.total_frames=150")
    train(cfg, tmp_path)
    state = torch.load(tmp_path / CHECKPOINT_FILE, weights_only=True)
    assert set(state) >= {"algo", "optimizers", "counters", "rng", "wandb_id", "buffer"}
    assert state["counters"]["frames"] == 150 and state["counters"]["updates"] == 2
    assert not any(k.startswith("final/") for k in read_metrics(tmp_path))  # final_episodes=0
    assert any("target_value_network_params" in k for k in state["algo"])
    assert any(k.endswith("sigma") for k in state["algo"])  # exploration annealing


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("control.frames_per_batch=60", "control.frames_per_batch"),
        ("control.replay.size=10", "control.replay.size"),
        ("control.exploration.sigma_end=0.9", "control.exploration.sigma_end"),
        ("control.compile=true", "control.compile"),  # quickstart: gn_maddpg
        ("control.embedding.graph=knn control.embedding.k=3", "control.embedding.k"),
        (
            "control.embedding.edge_features=true control.embedding.mode=frozen "
            "control.embedding.checkpoint=x.pt",
            "control.embedding.edge_features",
        ),
    ],
)
def test_settings_that_do_not_fit_together_name_the_key(tiny, tmp_path, override, key):
    with pytest.raises(RecipeError, match=key.replace(".", r"\.")):
        train(tiny(*override.split()), tmp_path)


@pytest.mark.parametrize(
    "graph",
    [["control.embedding.graph=knn", "control.embedding.k=1"], ["control.embedding.graph=radius"]],
)
def test_a_sparse_embedding_with_edge_features_trains(tiny, tmp_path, graph):
    cfg = tiny(*graph, "control.embedding.edge_features=true")
    result = train(cfg, tmp_path)
    assert result.frames == cfg.control.total_frames and result.updates > 0
    state = load_checkpoint(tmp_path / CHECKPOINT_FILE)
    assert state["algo"]["embedding.model.core.phi_e.0.weight"].shape[1] == 2 * 2 * 8 + 3  # e_k


def test_frozen_embedding_without_checkpoint_names_the_key(tiny, tmp_path):
    cfg = tiny("control.algorithm=gn_maddpg", "control.embedding.mode=frozen")
    with pytest.raises(RecipeError, match=r"control\.embedding\.checkpoint"):
        train(cfg, tmp_path)


def test_wandb_offline_run_stores_labels_config_summary_and_videos(tiny, tmp_path, monkeypatch):
    import json

    from PIL import Image

    from marl_gn.config import recipe_to_dict
    from wandb_read import read_offline_run

    monkeypatch.setenv("HOME", str(tmp_path))  # no W&B credentials, nothing synced
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    cfg = tiny(
        "control.total_frames=200",
        "control.eval.final_episodes=2",
        "env.max_steps=5",
        "control.eval.video=true",
        "logger.backends=[wandb]",
        "logger.wandb.mode=offline",
        "logger.wandb.tags=[mine]",
    )
    run_dir = tmp_path / "run"
    result = train(cfg, run_dir)
    stored = read_offline_run(run_dir)
    assert (stored.group, stored.job_type) == ("spread_paper", "gn_maddpg")
    assert sorted(stored.tags) == sorted(["mine", "simple_spread", "gn_maddpg", "torch", "N=3"])
    config = {k: v for k, v in stored.config.items() if k != "_wandb"}
    assert config == json.loads(json.dumps(recipe_to_dict(cfg)))  # the resolved recipe
    summary = stored.summary
    assert (summary["train/frames"], summary["train/updates"]) == (200, result.updates)
    assert summary["eval/normalized_score"] == pytest.approx(
        result.final_eval["eval/normalized_score"]
    )
    assert summary["final/normalized_score"] == pytest.approx(
        result.final["final/normalized_score"]
    )
    assert summary["time/elapsed_s"] > 0
    videos = {row["_step"]: row["eval/video"] for row in stored.history if "eval/video" in row}
    assert sorted(videos) == [100, 200]  # one video at every evaluation
    for step, video in videos.items():
        assert video["_type"] == "video-file"
        kept = run_dir / "videos" / f"eval_{step}.gif"
        assert stored.media_file(video).read_bytes() == kept.read_bytes()
        with Image.open(kept) as gif:
            assert gif.size == (700, 700)
    assert "eval/video" not in read_metrics(run_dir)  # the CSV keeps scalars only


@pytest.mark.parametrize(("mode", "changes"), [("frozen", False), ("finetune", True)])
def test_a_frozen_gn_stays_as_loaded_and_a_finetuned_one_learns(tiny, tmp_path, mode, changes):
    from marl_gn.graph import GNModule
    from marl_gn.graph.checkpoint import save_predictor

    kwargs = {"in_features": 4, "out_features": 4, "hidden_size": 8}
    torch.manual_seed(3)
    saved = GNModule(**kwargs)
    path = save_predictor(tmp_path / "gn.pt", saved, model_name="gn", model_kwargs=kwargs)
    cfg = tiny(f"control.embedding.mode={mode}", f"control.embedding.checkpoint={path}")
    result = train(cfg, tmp_path / "run")
    assert result.updates > 0
    trained = load_checkpoint(tmp_path / "run" / CHECKPOINT_FILE)["algo"]
    same = [torch.equal(trained[f"embedding.model.{k}"], v) for k, v in saved.state_dict().items()]
    assert all(same) if not changes else not all(same)


def test_a_warmup_longer_than_the_run_says_so(tiny, tmp_path, caplog):
    import logging

    cfg = tiny("control.total_frames=100", "control.warmup_frames=150")
    with caplog.at_level(logging.WARNING, logger="marl_gn"):
        result = train(cfg, tmp_path)
    assert result.updates == 0
    assert "makes no update" in caplog.text


def test_the_buffer_stores_the_local_views_as_the_update_computes_them(tmp_path):
    """A local-view learner's buffer holds the views at t and t + 1 of every transition, equal
    to the view module's on the replayed states; a buffer of rows without them stores none."""
    from marl_gn.control.trainer import _store
    from marl_gn.control.training import build_training

    from .conftest import tiny_recipe

    cfg = tiny_recipe("control.policy_obs=local", "control.critic_obs=local")
    run = build_training(cfg, tmp_path)
    assert run.store_views and run.buffer_holds_views()
    with torch.no_grad():
        batch = run.env.rollout(25, run.algo.collector_policy, break_when_any_done=False)
    _store(run, batch)
    sample = run.buffer.sample()
    (module,) = run.algo.replay_views()
    for td in (sample, sample.get("next")):
        stored = td.get(module.out_keys[0]).clone()
        assert torch.equal(stored, module(td.clone()).get(module.out_keys[0]))
    from marl_gn.control.builders import build_replay_buffer

    run.buffer = build_replay_buffer(cfg)  # as one restored from an older checkpoint
    run.buffer.extend(batch.reshape(-1).exclude(*run.algo.view_keys(), "collector"))
    assert not run.buffer_holds_views()
