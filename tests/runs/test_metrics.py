import csv
import math

import pytest
import torch

from marl_gn.config import LoggerConfig, WandbConfig
from marl_gn.runs import MetricLogger, check_metric_name, read_metrics
from wandb_read import find_offline_runs, read_offline_run


def test_csv_holds_every_logged_metric(tmp_path):
    with MetricLogger(tmp_path, LoggerConfig(console=False), name="t") as logger:
        logger.log({"train/loss": 1.5, "time/fps": torch.tensor(3.0)}, step=0)
        logger.log({"train/loss": 0.5, "eval/return": -2}, step=100)
        logger.log({"predict/error": float("nan")}, step=100)
    metrics = read_metrics(tmp_path)
    assert metrics["train/loss"] == [(0, 1.5), (100, 0.5)]
    assert metrics["time/fps"] == [(0, 3.0)]
    assert metrics["eval/return"] == [(100, -2.0)]
    assert math.isnan(metrics["predict/error"][0][1])
    with (tmp_path / "metrics.csv").open() as f:
        assert next(csv.reader(f)) == ["step", "metric", "value", "wall_time"]


def test_csv_is_flushed_at_every_call(tmp_path):
    logger = MetricLogger(tmp_path, LoggerConfig(console=False), name="t")
    logger.log({"train/x": 1.0}, step=1)
    assert read_metrics(tmp_path) == {"train/x": [(1, 1.0)]}
    logger.close()


def test_resume_drops_rows_after_the_checkpoint_step(tmp_path):
    with MetricLogger(tmp_path, LoggerConfig(console=False), name="t") as logger:
        for step in (10, 20, 30):
            logger.log({"train/x": float(step)}, step=step)
    with MetricLogger(tmp_path, LoggerConfig(console=False), name="t", resume_step=20) as logger:
        logger.log({"train/x": 30.5}, step=30)
    assert read_metrics(tmp_path)["train/x"] == [(10, 10.0), (20, 20.0), (30, 30.5)]


@pytest.mark.parametrize("name", ["loss", "training/loss", "train/", "eval/a b"])
def test_names_outside_the_scheme_are_rejected(tmp_path, name):
    with pytest.raises(
        ValueError, match="must start with one of train/, eval/, final/, predict/, time/"
    ):
        check_metric_name(name)
    with MetricLogger(tmp_path, LoggerConfig(console=False), name="t") as logger:
        with pytest.raises(ValueError, match=repr(name)):
            logger.log({name: 1.0}, step=0)


def test_non_scalar_tensor_is_rejected(tmp_path):
    with MetricLogger(tmp_path, LoggerConfig(console=False), name="t") as logger:
        with pytest.raises(ValueError, match="must be a scalar"):
            logger.log({"train/x": torch.ones(2)}, step=0)


def test_console_echo_goes_to_the_marl_gn_log(tmp_path, caplog):
    import logging

    logger_obj = logging.getLogger("marl_gn")
    caplog.set_level(logging.INFO, logger="marl_gn")
    logger_obj.addHandler(caplog.handler)
    try:
        with MetricLogger(tmp_path, LoggerConfig(), name="t") as logger:
            logger.log({"train/x": 0.125}, step=7)
    finally:
        logger_obj.removeHandler(caplog.handler)
    assert "step 7: train/x=0.125" in caplog.text


def test_wandb_offline_without_network_stores_the_logged_values(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))  # no netrc: no credentials
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.delenv("WANDB_MODE", raising=False)

    def no_network(*args, **kwargs):
        raise AssertionError("auto mode without credentials must not touch the network")

    monkeypatch.setattr("marl_gn.runs.wandb_mode.can_reach", no_network)
    config = LoggerConfig(backends=["wandb"], wandb=WandbConfig(tags=["test"]), console=False)
    run_dir = tmp_path / "run"
    with MetricLogger(run_dir, config, name="offline", hparams={"seed": 5}) as logger:
        assert logger.wandb_mode == "offline"
        run_id = logger.wandb_run_id
        logger.log({"train/loss": 0.5, "eval/return": -3.0}, step=10)
        logger.log({"train/loss": 0.25}, step=20)
        logger.set_summary({"eval/return": -2.5})
    assert len(find_offline_runs(run_dir)) == 1
    stored = read_offline_run(run_dir)
    assert stored.run_id == run_id
    rows = [{k: v for k, v in row.items() if not k.startswith("_")} for row in stored.history]
    assert rows == [{"train/loss": 0.5, "eval/return": -3.0}, {"train/loss": 0.25}]
    assert [row["_step"] for row in stored.history] == [10, 20]
    assert stored.summary["eval/return"] == -2.5
    assert stored.config["seed"] == 5
    assert read_metrics(run_dir)["train/loss"] == [(10, 0.5), (20, 0.25)]


def test_tensorboard_writes_event_files(tmp_path):
    config = LoggerConfig(backends=["tensorboard"], console=False)
    with MetricLogger(tmp_path, config, name="tb") as logger:
        logger.log({"train/x": 1.0}, step=1)
    assert list((tmp_path / "tb").rglob("events.out.tfevents.*"))


def test_log_video_without_wandb_keeps_the_csv_scalar_only(tmp_path):
    video = tmp_path / "v.gif"
    video.write_bytes(b"GIF89a")
    with MetricLogger(tmp_path, LoggerConfig(console=False), name="t") as logger:
        logger.log({"eval/return": 1.0}, step=5)
        logger.log_video("eval/video", video, step=5)
        logger.set_summary({"train/frames": 5})  # CSV-only: nothing to do
        with pytest.raises(ValueError, match="must start with one of"):
            logger.log_video("video", video, step=5)
    assert read_metrics(tmp_path) == {"eval/return": [(5, 1.0)]}
    assert video.read_bytes() == b"GIF89a"


def test_reading_a_run_file_that_is_still_being_written_waits_then_reads_what_is_there(
    tmp_path, caplog
):
    import logging
    import threading

    config = LoggerConfig(backends=["wandb"], console=False)
    with MetricLogger(tmp_path / "run", config, name="offline") as logger:
        logger.log({"train/loss": 0.5}, step=1)
    (path,) = find_offline_runs(tmp_path / "run")
    assert [row["train/loss"] for row in read_offline_run(path).history] == [0.5]  # waits
    complete = path.read_bytes()
    header = complete[:7]  # a file that W&B has only just opened: no record yet

    cut = tmp_path / "run-cut.wandb"
    cut.write_bytes(header)
    with caplog.at_level(logging.WARNING, logger="marl_gn"):
        stored = read_offline_run(cut, wait=0.3)
    assert stored.history == [] and stored.group == ""
    assert "no exit record" in caplog.text

    # the rest arrives while the reader waits: it returns the whole run
    late = tmp_path / "run-late.wandb"
    late.write_bytes(header)
    timer = threading.Timer(0.5, late.write_bytes, args=(complete,))
    timer.start()
    stored = read_offline_run(late, wait=10.0)
    timer.join()
    assert [row["train/loss"] for row in stored.history] == [0.5]


HEADER = "step,metric,value,wall_time\r\n"


def _written(tmp_path, *rows: str, tail: str = "") -> None:
    (tmp_path / "metrics.csv").write_text(HEADER + "".join(f"{r}\r\n" for r in rows) + tail)


def test_a_last_line_cut_by_a_kill_is_left_out_with_one_warning(tmp_path, caplog):
    import logging

    _written(tmp_path, "100,eval/return,-20.5,1.0", tail="200,eval/return,-2")  # of -20.716
    log = logging.getLogger("marl_gn")
    log.addHandler(caplog.handler)  # the marl_gn log may not propagate (setup_logging)
    try:
        assert read_metrics(tmp_path) == {"eval/return": [(100, -20.5)]}  # -2 never parsed
        assert read_metrics(tmp_path) == {"eval/return": [(100, -20.5)]}
    finally:
        log.removeHandler(caplog.handler)
    # one record, captured once or twice (by the handler above and, where marl_gn propagates, by
    # caplog's own): count records, not captures
    warnings = list({id(r): r for r in caplog.records if "no line end" in r.message}.values())
    assert len(warnings) == 1 and "metrics.csv" in warnings[0].message


@pytest.mark.parametrize("tail", ["step,met", "100", "100,eval/return,-20.7,1.0\r"])
def test_a_cut_anywhere_in_the_last_line_leaves_only_the_whole_rows(tmp_path, tail):
    (tmp_path / "metrics.csv").write_text(
        (HEADER if tail != "step,met" else "") + tail
    )  # the header itself cut, a step, a row without its \n
    assert read_metrics(tmp_path) == {}


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (HEADER + "100,eval/return\r\n", "line 2 is not a metrics row"),
        (HEADER + "x,eval/return,1.0,1.0\r\n", "line 2 is not a metrics row"),
        ("a,b\r\n1,2\r\n", "is not a metrics file: its first line is 'a,b'"),
    ],
    ids=["short-row", "bad-step", "other-header"],
)
def test_a_file_that_is_not_a_metrics_file_says_where_and_what_to_do(tmp_path, content, message):
    from marl_gn.errors import FileFormatError

    (tmp_path / "metrics.csv").write_text(content)
    with pytest.raises(FileFormatError, match=message) as err:
        read_metrics(tmp_path)
    assert str(tmp_path / "metrics.csv") in str(err.value) and "; " in str(err.value)


@pytest.mark.parametrize("resume_step", [None, 100])
def test_continuing_a_file_whose_last_row_was_cut_never_joins_two_rows(tmp_path, resume_step):
    _written(tmp_path, "100,eval/return,-20.5,1.0", tail="200,eval/return,-2")
    with MetricLogger(
        tmp_path, LoggerConfig(console=False), name="t", resume_step=resume_step
    ) as logger:
        logger.log({"eval/return": -19.0}, step=200)
    assert read_metrics(tmp_path) == {"eval/return": [(100, -20.5), (200, -19.0)]}
    assert (tmp_path / "metrics.csv").read_text().count("step,metric") == 1
