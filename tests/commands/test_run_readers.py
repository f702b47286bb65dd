"""Every command that reads a run folder works on the run of every shipped control recipe
(issue 25, kind 5): ``evaluate`` (with ``--num-agents`` and ``--video``), ``plot``, the run as
the expert of a prediction, and the sweep summary. Each recipe is trained tiny once per session
(the ``recipe_run`` fixture, shared with ``test_recipes.py``); the readers run in-process, as the
``marl-gn`` command runs them, and only read the folders."""

import csv
import shutil

import pytest
import yaml

from commandline import train_recipes
from marl_gn.cli import main
from marl_gn.config import RecipeError

TRAIN_RECIPES = train_recipes()
VIDEO_RECIPES = ["quickstart", "spread_gn_maddpg_pretrained_action", "tag_maddpg"]
"""Recipes whose evaluation video is written too (a GN policy, a pretrained one, two groups)."""


def errors(err: str) -> list[str]:
    assert "Traceback" not in err, err
    return [line for line in err.splitlines() if line.startswith("marl-gn: error:")]


def _runs_at_any_n(cfg) -> bool:
    c = cfg.control
    return c.share_params and not c.agent_id and c.policy_obs in ("local", "entity")


@pytest.mark.parametrize("recipe", TRAIN_RECIPES)
def test_evaluate_reads_the_run_at_its_n_and_at_another_or_says_why_not(recipe, recipe_run, capsys):
    cfg, result, run_dir = recipe_run(recipe)
    capsys.readouterr()  # what training it printed, if this test trained it
    assert main(["evaluate", str(run_dir), "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert f"frames: {result.frames}" in out and "episodes: 2" in out
    assert "eval/return: " in out
    n = cfg.env.num_agents or 3
    code = main(["evaluate", str(run_dir), "--episodes", "2", "--num-agents", str(n + 1)])
    out, err = capsys.readouterr()
    if _runs_at_any_n(cfg):
        assert code == 0, err
        assert f"agents: {n + 1}" in out
    else:
        assert code == 2 and len(errors(err)) == 1, err


@pytest.mark.parametrize("recipe", VIDEO_RECIPES)
def test_evaluate_writes_a_video_of_the_run(recipe, recipe_run, tmp_path, capsys):
    _, _, run_dir = recipe_run(recipe)
    capsys.readouterr()
    video = tmp_path / "eval.gif"
    assert main(["evaluate", str(run_dir), "--episodes", "2", "--video", str(video)]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == f"video: {video}"
    assert video.stat().st_size > 0


@pytest.mark.parametrize("recipe", TRAIN_RECIPES)
def test_plot_finds_and_reads_the_run_and_its_stages(recipe, recipe_run):
    """What ``marl-gn plot`` computes before it draws: the learning curves, the final values
    against N, the diagnostics' panels, a prediction stage's errors against the horizon."""
    from marl_gn.analysis.against import against_curves
    from marl_gn.analysis.curves import horizon_curves, learning_curves
    from marl_gn.analysis.diagnostics import PANELS, panel_metrics
    from marl_gn.analysis.grouping import load_runs

    cfg, _, run_dir = recipe_run(recipe)
    (run,) = load_runs([run_dir])  # the run alone, not its stages' runs
    assert run.kind == "train" and run.path == run_dir
    curves = learning_curves([run])
    assert {c.group for c in curves} == {cfg.control.algorithm}
    assert all(c.n_seeds == 1 for c in curves)
    panels = {title: panel_metrics([run], patterns) for title, patterns, _ in PANELS}
    if cfg.env.task != "simple_spread":  # a score between random and greedy needs the greedy
        assert not panels.pop("normalized score")
    assert all(panels.values()), panels  # --diagnostics has something to draw in every panel
    if cfg.env.num_agents is not None:
        (score, *_) = against_curves([run], "env.num_agents")
        assert score.steps.tolist() == [cfg.env.num_agents]
    if (run_dir / "pretrain").is_dir():
        (stage,) = load_runs([run_dir / "pretrain"])
        assert stage.kind == "predict"
        if stage.config.predict.target == "state":
            assert horizon_curves([stage])


def test_plot_draws_runs(recipe_run, tmp_path, capsys):
    """``marl-gn plot`` end to end on two runs (drawing costs seconds a run; every run is read
    above): a pretrained GN policy, and one of two groups."""
    folders = [str(recipe_run(r)[2]) for r in ("spread_gn_maddpg_pretrained_state", "tag_maddpg")]
    capsys.readouterr()
    out = tmp_path / "plot.png"
    assert main(["plot", *folders, "--out", str(out)]) == 0, capsys.readouterr().err
    with open(tmp_path / "curves.csv") as f:
        groups = {row["group"] for row in csv.DictReader(f)}
    assert groups == {"gn_maddpg, simple_spread", "maddpg, simple_tag"}


@pytest.mark.parametrize("recipe", TRAIN_RECIPES)
def test_the_run_is_the_expert_of_a_prediction_or_says_why_not(recipe, recipe_run):
    from marl_gn.envs import make_env
    from marl_gn.prediction import collect_trajectories, make_data_policy

    cfg, _, run_dir = recipe_run(recipe)
    e = cfg.env
    env = make_env(
        "simple_spread", num_agents=e.num_agents, num_envs=2, max_steps=5, backend=e.backend
    )
    if e.task != "simple_spread":  # prediction data are Cooperative Navigation's
        with pytest.raises(RecipeError, match=f"predict.expert: {run_dir} acts on "):
            make_data_policy("checkpoint", env, expert=run_dir)
        return
    data = collect_trajectories(env, make_data_policy("checkpoint", env, expert=run_dir))
    assert data.action.shape == (2, 5, e.num_agents, 5)
    assert bool(data.action.isfinite().all())


def test_a_gn_maddpg_run_is_the_expert_of_marl_gn_predict(recipe_run, tmp_path):
    _, _, run_dir = recipe_run("quickstart")
    tiny = ["predict.iterations=2", "predict.eval_every=2", "predict.episodes_per_refresh=2"]
    args = ["predict", "predict_action_gn", *tiny, "predict.eval_episodes=2"]
    expert = ["predict.policy=checkpoint", f"predict.expert={run_dir}"]
    assert main([*args, *expert, f"run.dir={tmp_path / 'p'}"]) == 0
    assert (tmp_path / "p" / "predictor.pt").is_file()


@pytest.mark.parametrize("recipe", TRAIN_RECIPES)
def test_the_sweep_summary_reads_the_run(recipe, recipe_run, tmp_path):
    from marl_gn.runs import read_metrics
    from marl_gn.sweep.plan import SweepPlan

    _, _, run_dir = recipe_run(recipe)
    sweep_dir, seed_dir = tmp_path / "sweep", tmp_path / "sweep" / "seed0"
    seed_dir.mkdir(parents=True)
    for name in ("recipe.yaml", "metrics.csv"):  # what a sweep job leaves, and its job.yaml
        shutil.copy(run_dir / name, seed_dir / name)
    (seed_dir / "job.yaml").write_text(yaml.safe_dump({"status": "done"}))
    plan = SweepPlan(recipe, str(run_dir / "recipe.yaml"), "train", (0,))
    (sweep_dir / "sweep.yaml").write_text(yaml.safe_dump(plan.to_dict()))
    assert main(["sweep", "--summarize", str(sweep_dir)]) == 0
    with open(sweep_dir / "summary.csv") as f:
        (row,) = list(csv.DictReader(f))
    final = read_metrics(run_dir)["final/return"][-1][1]  # the final evaluation stands
    assert row["seeds_done"] == "1" and float(row["eval/return_mean"]) == pytest.approx(final)
