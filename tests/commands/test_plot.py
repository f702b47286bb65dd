"""``marl-gn plot``: the command on generated run folders, and its one-line errors."""

from pathlib import Path

from marl_gn.cli import main
from marl_gn.config import LoggerConfig, load_recipe, save_recipe
from marl_gn.runs import MetricLogger


def write_run(path, *, algorithm="maddpg", seed=0, evals=3):
    """A training run folder: eval/return = seed + step / 100 at steps 100, 200, ..."""
    path = Path(path)
    path.mkdir(parents=True)
    save_recipe(
        load_recipe({"seed": seed}, [f"control.algorithm={algorithm}"]), path / "recipe.yaml"
    )
    with MetricLogger(path, LoggerConfig(console=False), name="demo") as logger:
        for step in range(100, 100 * evals + 1, 100):
            logger.log({"eval/return": seed + step / 100, "time/elapsed_s": step / 50}, step=step)
    return path


def test_plot_writes_the_figure_and_prints_the_files(tmp_path, marl_gn):
    for algo in ("ddpg", "gn_maddpg"):
        write_run(tmp_path / "runs" / algo / "seed0", algorithm=algo)
        short = write_run(tmp_path / "runs" / algo / "seed1", algorithm=algo, seed=1, evals=2)
    out = marl_gn("plot", str(tmp_path / "runs"), "--out", str(tmp_path / "figs" / "fig.png"))
    assert out.returncode == 0, out.stderr
    printed = out.stdout.split()
    figs = tmp_path / "figs"
    assert printed == [str(figs / "fig.png"), str(figs / "fig.svg"), str(figs / "curves.csv")]
    assert all(Path(p).stat().st_size > 0 for p in printed)
    assert f"cut short: {short} (2 of 3 steps)" in out.stderr
    rows = (figs / "curves.csv").read_text().splitlines()
    assert rows[0] == "group,metric,step,time_s,mean,low,high,seeds"
    # two common steps per algorithm; mean of seed 0 and 1 at step 200 is 2.5
    assert len(rows) == 1 + 2 * 2 and rows[2].startswith("ddpg,eval/return,200,4.0,2.5,")


def test_plot_defaults_to_plot_png_in_the_current_directory(tmp_path, monkeypatch, capsys):
    write_run(tmp_path / "run")
    monkeypatch.chdir(tmp_path)
    assert main(["plot", "run", "--group-by", "seed", "--metrics", "eval/return"]) == 0
    assert capsys.readouterr().out.split() == ["plot.png", "plot.svg", "curves.csv"]
    assert (tmp_path / "plot.svg").read_text().count("<svg") == 1


def test_plot_errors_are_one_line_with_exit_2(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    run = write_run(tmp_path / "runs" / "a")
    cases = {
        ("plot", str(tmp_path / "empty")): "no run folder (recipe.yaml and metrics.csv)",
        ("plot", str(run), "--metrics", "eval/nope"): "--metrics: no run has the metric",
        ("plot", str(run), "--group-by", "control.nope"): "--group-by: unknown recipe key",
        ("plot", str(run), "--diagnostics"): "--diagnostics: no run logged diagnostics",
    }
    for args, message in cases.items():
        assert main([*args, "--out", str(tmp_path / "x.png")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("marl-gn: error: ") and message in err and err.count("\n") == 1
    (run / "recipe.yaml").write_text("env: [\n")
    assert main(["plot", str(run), "--out", str(tmp_path / "x.png")]) == 2
    assert f"{run / 'recipe.yaml'}: " in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_plot_diagnostics_draws_the_panels(tmp_path, capsys):
    """On metrics named as a training run logs them (tests/control/test_trainer.py checks that a
    tiny run's metrics.csv fills every panel)."""
    run = write_run(tmp_path / "run", evals=2)
    names = ["eval/normalized_score", "eval/reference/nearest_landmark", "eval/agents/q",
             "eval/agents/mc_return", "train/agents/td_error", "train/agents/actor_grad_norm",
             "train/embedding/grad_norm", "train/agents/action_saturation",
             "train/agents/action_mean", "train/agents/exploration_scale"]  # fmt: skip
    with MetricLogger(run, LoggerConfig(console=False), name="demo") as logger:
        for step in (100, 200):
            logger.log({name: step / 1000 for name in names}, step=step)
        logger.log({"final/normalized_score": 0.3}, step=200)
    assert main(["plot", str(run), "--diagnostics", "--out", str(tmp_path / "d")]) == 0
    assert capsys.readouterr().out.split() == [str(tmp_path / "d.png"), str(tmp_path / "d.svg")]
    assert (tmp_path / "d.png").stat().st_size > 0
    assert main(["plot", str(run), "--diagnostics", "--against", "env.num_agents"]) == 2
    assert "--diagnostics: draws its own panels" in capsys.readouterr().err
