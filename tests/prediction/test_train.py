import pytest
import torch

from commandline import overridden
from marl_gn.config import RecipeError, load_recipe
from marl_gn.graph.checkpoint import load_predictor
from marl_gn.prediction.data import collect_trajectories, make_data_policy
from marl_gn.prediction.train import PREDICTOR_FILE, _make_envs, train_predictor
from marl_gn.runs import read_metrics
from marl_gn.runs.seeding import setup_runtime

TINY = [
    "env.max_steps=25",
    "predict.horizon=20",
    "predict.episodes_per_refresh=8",
    "predict.refresh_every=200",
    "predict.eval_episodes=8",
    "predict.eval_every=200",
    "predict.progress=false",
]


def run(tmp_path, recipe, *overrides):
    cfg = load_recipe(recipe, overridden(TINY, overrides, ["logger.console=false"]))
    summary = train_predictor(cfg, tmp_path)
    return summary, read_metrics(tmp_path)


@pytest.mark.parametrize(("name", "iterations", "window"), [("in", 400, 1), ("gn", 300, 8)])
def test_brief_training_beats_constant_baselines_on_held_out_one_step_error(
    tmp_path, name, iterations, window
):
    summary, metrics = run(
        tmp_path,
        "predict_state_gn",
        f"predict.model.name={name}",
        f"predict.iterations={iterations}",
        f"predict.window={window}",
    )
    learnt = summary.metrics["predict/one_step_mse"]
    for baseline in ("constant_state", "constant_velocity"):
        assert learnt < metrics[f"predict/baseline/{baseline}/one_step_mse"][0][1]
    assert metrics["predict/baseline/exact_physics/one_step_mse"][0][1] < 1e-10
    loss = [v for _, v in metrics["predict/train_loss"]]
    assert loss[-1] < loss[0]
    for file in ("errors.md", "errors.csv", "rollouts.pt", "rollout_x.png", "horizon_errors.png"):
        assert (tmp_path / file).stat().st_size > 0
    table = (tmp_path / "errors.md").read_text()
    assert "| model | protocol | h1 | h5 | h20 |" in table
    for row in (f"| {name} | recursive |", "| constant_velocity | given_velocity |"):
        assert row in table


def test_saved_predictor_rebuilds_with_its_metadata(tmp_path):
    run(tmp_path, "predict_state_gn", "predict.iterations=20")
    model, info = load_predictor(tmp_path / PREDICTOR_FILE)
    assert info["model_name"] == "gn" and info["meta"]["num_agents"] == 3
    assert info["meta"]["target"] == "state" and len(info["meta"]["scale"]) == 4
    out, hidden = model(torch.zeros(5, 3, 9))
    assert out.shape == (5, 3, 4) and hidden.shape == (5, 3, 8)
    # the statistics of E over its training data (one collection: refresh_every > iterations)
    cfg = load_recipe("predict_state_gn", overridden(TINY, ["predict.iterations=20"]))
    setup_runtime(cfg)  # the same seeds, envs and random draws as the run
    train_env, _ = _make_envs(cfg)
    data = collect_trajectories(train_env, make_data_policy("random", train_env))
    x = torch.cat([data.state, data.action], -1)
    h, seen = None, []
    with torch.no_grad():
        for t in range(x.shape[1]):
            h = model(x[:, t], h)[1]
            seen.append(h)
    e = torch.stack(seen, 1).reshape(-1, 8)
    torch.testing.assert_close(torch.tensor(info["meta"]["embedding_mean"]), e.mean(0))
    torch.testing.assert_close(torch.tensor(info["meta"]["embedding_std"]), e.std(0, correction=0))


def test_models_without_a_hidden_graph_store_no_embedding_statistics(spread_data):
    from marl_gn.prediction.models import Predictor, model_kwargs
    from marl_gn.prediction.train import PredictionSetup, embedding_meta

    setup = PredictionSetup("state", "node_state", 3, 9, 4)
    for name, stored in (("in", set()), ("gn", {"embedding_mean", "embedding_std"})):
        kwargs = model_kwargs(name, num_agents=3, in_features=9, out_features=4)
        assert set(embedding_meta(Predictor(name, kwargs), setup, spread_data[3])) == stored


@pytest.mark.parametrize("inputs", ["node_state", "observation"])
def test_action_prediction_learns_the_expert(tmp_path, inputs):
    summary, metrics = run(
        tmp_path,
        "predict_action_gn",
        f"predict.inputs={inputs}",
        "predict.iterations=400",
        "predict.window=2",
        "predict.model.name=in",
        "predict.model.hidden_size=32",
        "predict.refresh_every=50",
    )
    final = summary.metrics
    assert 0.0 <= final["predict/direction_agreement"] <= 1.0
    loss = [v for _, v in metrics["predict/train_loss"]]
    assert loss[-1] < loss[0]
    if inputs == "observation":  # with the landmarks in view the expert is learnable
        assert final["predict/action_mse"] < 0.9 * final["predict/mean_action_mse"]


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (["env.task=simple_tag"], "env.task"),
        (["predict.horizon=100", "env.max_steps=50"], "predict.horizon"),
        (["predict.window=30", "env.max_steps=25", "predict.horizon=20"], "predict.window"),
        (["predict.target=action", "predict.policy=random"], "predict.policy"),
    ],
)
def test_settings_that_cannot_go_together(tmp_path, overrides, key):
    from marl_gn.config import check_predict

    cfg = load_recipe("predict_state_gn", overrides)
    with pytest.raises(RecipeError) as info:
        check_predict(cfg)
    assert info.value.key == key


def test_one_step_rollout_loss_is_the_error_of_the_predicted_change(spread_data):
    from marl_gn.prediction.models import Predictor, model_kwargs
    from marl_gn.prediction.train import rollout_loss, window_loss

    torch.manual_seed(0)
    predictor = Predictor("in", model_kwargs("in", num_agents=3, in_features=9, out_features=4))
    batch = spread_data[3].sample_windows(16, 6, torch.Generator().manual_seed(1))
    scale = torch.tensor([0.5, 0.5, 0.1, 0.1])
    x = torch.cat([batch.state, batch.action], dim=-1)
    y = (batch.next_state - batch.state) / scale
    one_step = rollout_loss(predictor, scale, batch, "one_step")
    torch.testing.assert_close(one_step, window_loss(predictor, x, y))
    recursive = rollout_loss(predictor, scale, batch, "recursive")
    assert recursive > one_step  # errors compound when predictions are fed back


RESUMED = [  # 40 iterations: new data at 8, 15, 22..., losses logged every 3, checkpoints every 10
    "env.max_steps=6",
    "predict.horizon=5",
    "predict.window=3",
    "predict.iterations=40",
    "predict.batch_size=16",
    "predict.episodes_per_refresh=2",
    "predict.eval_episodes=2",
    "predict.refresh_every=7",
    "predict.log_every=3",
    "predict.eval_every=15",
    "predict.checkpoint_every=10",
    "predict.progress=false",
    "logger.console=false",
]


class _Crash(Exception):
    pass


def _learning_curves(run_dir):
    """Every metric but the timings, as logged."""
    return {k: v for k, v in read_metrics(run_dir).items() if not k.startswith("time/")}


def _same_predictor(a, b):
    (first, meta), (second, other) = (load_predictor(d / PREDICTOR_FILE) for d in (a, b))
    assert meta == other
    for name, value in first.state_dict().items():
        assert torch.equal(second.state_dict()[name], value), name


@pytest.mark.parametrize(
    ("recipe", "overrides"),
    [
        ("predict_state_gn", ["env.backend=pettingzoo"]),  # mpe2's NumPy generators
        ("predict_action_gn", ["env.backend=torch", "predict.model.name=in"]),  # the greedy expert
    ],
)
def test_killed_and_resumed_run_gives_the_same_metrics(tmp_path, recipe, overrides):
    from marl_gn.prediction.checkpoint import CHECKPOINT_FILE, load_prediction_checkpoint

    cfg = load_recipe(recipe, [*RESUMED, *overrides])
    whole = train_predictor(cfg, tmp_path / "whole")

    def crash(it):
        if it == 25:  # after the checkpoint at 20, a refresh at 22 and a logged loss at 24
            raise _Crash

    with pytest.raises(_Crash):
        train_predictor(cfg, tmp_path / "resumed", on_iteration=crash)
    saved = load_prediction_checkpoint(tmp_path / "resumed" / CHECKPOINT_FILE)["counters"]
    assert (saved["iteration"], saved["refreshes"], saved["logged_at"]) == (20, 3, 18)
    assert 24 in [s for s, _ in read_metrics(tmp_path / "resumed")["predict/train_loss"]]
    resumed = train_predictor(cfg, tmp_path / "resumed", resume=True)
    assert resumed.metrics == whole.metrics
    assert _learning_curves(tmp_path / "resumed") == _learning_curves(tmp_path / "whole")
    _same_predictor(tmp_path / "resumed", tmp_path / "whole")
    if cfg.predict.target == "state":
        for name in ("errors.csv", "errors.md"):
            assert (tmp_path / "resumed" / name).read_text() == (
                tmp_path / "whole" / name
            ).read_text()
    with pytest.raises(RecipeError, match="is finished"):
        train_predictor(cfg, tmp_path / "resumed", resume=True)


def test_a_signal_in_the_loop_checkpoints_that_iteration_and_the_resume_finishes_the_run(tmp_path):
    import os
    import signal

    from marl_gn.prediction.checkpoint import CHECKPOINT_FILE, load_prediction_checkpoint

    cfg = load_recipe("predict_state_gn", [*RESUMED, "env.backend=torch"])
    whole = train_predictor(cfg, tmp_path / "whole")

    def ctrl_c(it):
        if it == 13:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        train_predictor(cfg, tmp_path / "resumed", on_iteration=ctrl_c)
    saved = load_prediction_checkpoint(tmp_path / "resumed" / CHECKPOINT_FILE)["counters"]
    assert saved["iteration"] == 13
    assert max(s for s, _ in read_metrics(tmp_path / "resumed")["predict/train_loss"]) == 12
    resumed = train_predictor(cfg, tmp_path / "resumed", resume=True)
    assert resumed.metrics == whole.metrics
    assert _learning_curves(tmp_path / "resumed") == _learning_curves(tmp_path / "whole")
