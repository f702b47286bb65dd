"""``marl-gn sweep`` as a user runs it: a real tiny grid, its folders and its summary."""

import csv

import pytest
import yaml

from marl_gn.analysis.stats import bootstrap_ci
from marl_gn.cli import main
from marl_gn.runs import read_metrics

LRS = ("0.01", "0.001")


def _read_csv(path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_sweep_writes_one_run_per_point_and_seed_and_the_summary(
    tiny_overrides, tmp_path, capsys, monkeypatch
):
    """The command in this process (``marl_gn.cli.main``; the basic launcher runs its jobs in
    the command's process)."""
    sweep_dir = tmp_path / "sweep"
    monkeypatch.chdir(tmp_path)  # Hydra must leave nothing in the working directory
    args = ["sweep", "spread_maddpg", "--seeds", "0-1", "control.actor_lr=0.01,0.001"]
    code = main([*args, *tiny_overrides, "--dir", str(sweep_dir)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "sweep: 4 runs (2 points x 2 seeds) of marl-gn train spread_maddpg" in out
    for i, (lr, seed) in enumerate([(lr, s) for lr in LRS for s in (0, 1)], start=1):
        assert f"sweep [{i}/4] control.actor_lr={lr} seed={seed}: done in" in out

    runs = {p.parent.relative_to(sweep_dir).as_posix() for p in sweep_dir.rglob("recipe.yaml")}
    assert runs == {f"control.actor_lr={lr}/seed{s}" for lr in LRS for s in (0, 1)}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep"]
    assert not list(sweep_dir.rglob(".hydra"))
    top = {p.name for p in sweep_dir.iterdir()}
    assert top == {
        "sweep.yaml",
        "multirun.yaml",
        "summary.csv",
        "summary.md",
        *(f"control.actor_lr={lr}" for lr in LRS),
    }
    plan = yaml.safe_load((sweep_dir / "sweep.yaml").read_text())
    assert plan["seeds"] == [0, 1] and plan["grid"] == {"control.actor_lr": list(LRS)}
    assert plan["launcher"] == "basic" and plan["command"] == "train"

    final = {}
    for lr in LRS:
        for seed in (0, 1):
            run = sweep_dir / f"control.actor_lr={lr}" / f"seed{seed}"
            recipe = yaml.safe_load((run / "recipe.yaml").read_text())
            assert recipe["seed"] == seed and recipe["control"]["actor_lr"] == float(lr)
            assert recipe["run"]["dir"] == str(run)
            assert yaml.safe_load((run / "job.yaml").read_text())["status"] == "done"
            assert (run / "checkpoint.pt").is_file() and (run / "learning_curve.png").is_file()
            metrics = read_metrics(run)
            final[lr, seed] = {m: v[-1][1] for m, v in metrics.items() if m.startswith("eval/")}

    rows = _read_csv(sweep_dir / "summary.csv")
    assert [(r["control.actor_lr"], r["seeds"], r["seeds_done"]) for r in rows] == [
        (lr, "2", "2") for lr in LRS
    ]
    for row, lr in zip(rows, LRS, strict=True):
        for name in ("eval/return", "eval/normalized_score", "eval/collisions"):
            ci = bootstrap_ci([final[lr, 0][name], final[lr, 1][name]])
            assert float(row[f"{name}_mean"]) == pytest.approx(float(ci.mean), rel=1e-12)
            assert float(row[f"{name}_low"]) == pytest.approx(float(ci.low), rel=1e-12)
            assert float(row[f"{name}_high"]) == pytest.approx(float(ci.high), rel=1e-12)
    md = (sweep_dir / "summary.md").read_text()
    assert md in out and "| 0.001 | 2/2 |" in md

    csv_text = (sweep_dir / "summary.csv").read_text()
    (sweep_dir / "summary.csv").unlink()
    (sweep_dir / "summary.md").unlink()
    assert main(["sweep", "--summarize", str(sweep_dir)]) == 0, capsys.readouterr().err
    assert (sweep_dir / "summary.csv").read_text() == csv_text
    assert (sweep_dir / "summary.md").read_text() == md


def test_a_failed_run_is_marked_and_the_others_kept_with_joblib(tiny_overrides, tmp_path, capfd):
    """The command in this process (``marl_gn.cli.main``); its jobs in joblib's workers, which
    print their lines to the file descriptors they inherit (``capfd``)."""
    # it exists (so the recipe passes the checks) but is torn: the job fails when it loads it
    broken = tmp_path / "broken.pt"
    broken.write_bytes(b"PK\x03\x04 torn")
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    sweep_dir = tmp_path / "sweep"
    code = main(
        [
            "sweep",
            "quickstart",
            *tiny_overrides,
            "control.embedding.mode=joint,frozen",  # frozen loads the (torn) checkpoint: fails
            f"control.embedding.checkpoint={broken}",
            "--seeds",
            "0",
            "--launcher",
            "joblib",
            "--jobs",
            "2",
            "--dir",
            str(sweep_dir),
        ]
    )
    out, err = capfd.readouterr()
    assert code == 1, err
    failed = sweep_dir / "control.embedding.mode=frozen" / "seed0"
    assert f"1 of 2 runs not done: {failed}" in err
    assert "seed=0: FAILED (FileFormatError" in out
    job = yaml.safe_load((failed / "job.yaml").read_text())
    assert (
        job["status"] == "failed"
        and "broken.pt: is not a marl_gn predictor checkpoint" in job["error"]
    )
    assert "Traceback" in (failed / "log.txt").read_text()

    rows = {r["control.embedding.mode"]: r for r in _read_csv(sweep_dir / "summary.csv")}
    assert (rows["joint"]["seeds_done"], rows["frozen"]["seeds_done"]) == ("1", "0")
    assert rows["frozen"]["seeds_missing"] == "0" and rows["frozen"]["eval/return_mean"] == ""
    joint = read_metrics(sweep_dir / "control.embedding.mode=joint" / "seed0")["eval/return"]
    assert float(rows["joint"]["eval/return_mean"]) == pytest.approx(joint[-1][1], rel=1e-12)
    assert (
        "- `control.embedding.mode=frozen/seed0`: failed" in (sweep_dir / "summary.md").read_text()
    )

    launcher = yaml.safe_load((sweep_dir / "multirun.yaml").read_text())["hydra"]["launcher"]
    assert launcher["_target_"].endswith("JoblibLauncher") and launcher["n_jobs"] == 2


def test_a_bad_value_fails_before_any_job_runs(tmp_path, capsys):
    sweep_dir = tmp_path / "sweep"
    code = main(["sweep", "quickstart", "control.algorithm=ddpg,iddpg", "--dir", str(sweep_dir)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "control.algorithm: invalid value 'iddpg'" in err[0]
    assert not sweep_dir.exists()
    assert main(["sweep", "--summarize", str(tmp_path)]) == 2
    assert "holds no sweep.yaml" in capsys.readouterr().err


def test_a_key_given_twice_in_the_recipe_or_the_sweep_file_is_refused(tmp_path, capsys):
    recipe = tmp_path / "twice.yaml"
    recipe.write_text("extends: quickstart\nseed: 1\nseed: 2\n")
    sweep_dir = tmp_path / "sweep"
    assert main(["sweep", str(recipe), "control.actor_lr=0.1,0.2", "--dir", str(sweep_dir)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"marl-gn: error: {recipe}: duplicate key 'seed' (lines 2 and 3); write each key once"
    ]
    assert not sweep_dir.exists()
    sweep_dir.mkdir()
    (sweep_dir / "sweep.yaml").write_text("recipe: quickstart\nseeds: [0]\nseeds: [1]\n")
    assert main(["sweep", "--summarize", str(sweep_dir)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"marl-gn: error: {sweep_dir / 'sweep.yaml'}: duplicate key 'seeds' (lines 2 "
        "and 3); write each key once"
    ]


def test_submitit_local_runs_each_job_as_its_own_process_with_the_same_results(
    marl_gn, tiny_overrides, tmp_path
):
    """The path a SLURM cluster takes (``submitit_slurm`` differs only in the executor): the
    jobs run in submitit's worker processes and give the metrics of a plain run of the seed."""
    from marl_gn.config import load_recipe
    from marl_gn.control import train

    sweep_dir = tmp_path / "sweep"
    out = marl_gn(
        "sweep",
        "spread_ddpg",
        "--seeds",
        "0-1",
        *tiny_overrides,
        "--launcher",
        "submitit_local",
        "--dir",
        str(sweep_dir),
        cwd=tmp_path,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    assert "launcher submitit_local" in out.stdout
    jobs = {p.parent.name: yaml.safe_load(p.read_text()) for p in sweep_dir.rglob("job.yaml")}
    assert set(jobs) == {"seed0", "seed1"} and all(j["status"] == "done" for j in jobs.values())
    workers = {int(p.name) for p in (sweep_dir / ".submitit").iterdir() if p.name.isdigit()}
    assert len(workers) == 2  # one submitit job (a process of its own) per run

    plain = tmp_path / "plain"
    cfg = load_recipe("spread_ddpg", [*tiny_overrides, f"run.dir={plain}"], command="train")
    plain.mkdir()
    train(cfg, plain)

    def curve(run):
        return [
            (r["step"], r["metric"], r["value"])
            for r in _read_csv(run / "metrics.csv")
            if not r["metric"].startswith("time/")
        ]

    assert any(m == "eval/return" for _, m, _ in curve(plain))
    assert curve(sweep_dir / "seed0") == curve(plain)
