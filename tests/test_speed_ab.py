"""benchmarks/speed_ab.py on hand-written run folders: the split and the behaviour are read from
the metrics, a changed metric is named, and the ratios skip parts too short to time."""

from pathlib import Path

from commandline import benchmark_module


def _module():
    return benchmark_module("speed_ab")


def _run(folder: Path, loss: float, elapsed: float, collect: float, update: float) -> Path:
    folder.mkdir(parents=True)
    rows = ["step,metric,value,wall_time", f"100,train/loss_value,{loss},0"]
    rows += [f"200,time/elapsed_s,{elapsed},0", f"200,time/split/collect_s,{collect},0"]
    rows += [f"200,time/split/update_s,{update},0", "200,time/split/eval_s,0.01,0"]
    rows += ["200,time/split/checkpoint_s,0.0,0", "200,eval/return,-3.5,0"]
    (folder / "metrics.csv").write_text("\n".join(rows) + "\n")
    return folder


def test_a_run_is_read_into_its_split_and_its_behaviour(tmp_path):
    ab = _module()
    run = ab.read_run(_run(tmp_path / "a", 0.25, 10.0, 4.0, 6.0), wall_s=12.0)
    assert (run["elapsed_s"], run["collect_s"], run["update_s"]) == (10.0, 4.0, 6.0)
    assert run["fps"] == 200 / 12.0
    assert run["behaviour"] == [("100", "train/loss_value", "0.25"), ("200", "eval/return", "-3.5")]


def test_the_first_changed_metric_is_named_and_equal_runs_are_identical(tmp_path):
    ab = _module()
    a = ab.read_run(_run(tmp_path / "a", 0.25, 10.0, 4.0, 6.0), wall_s=12.0)
    b = ab.read_run(_run(tmp_path / "b", 0.25, 5.0, 2.0, 3.0), wall_s=6.0)  # faster, same
    c = ab.read_run(_run(tmp_path / "c", 0.26, 5.0, 2.0, 3.0), wall_s=6.0)
    assert ab.first_difference(a["behaviour"], b["behaviour"]) is None
    assert "train/loss_value" in ab.first_difference(a["behaviour"], c["behaviour"])
    ratios = ab.speedups([a], [b])
    assert ratios == {"elapsed_s": 2.0, "collect_s": 2.0, "update_s": 2.0}  # eval too short
