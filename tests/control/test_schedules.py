"""Learning-rate schedules and Adam's epsilon: the rates of every update, saved and restored."""

import math

import pytest

from marl_gn.control.builders import build_optimizers
from marl_gn.control.schedules import build_schedulers, lr_factor, planned_updates, rebase


def _rates(optimizers):
    return {name: [g["lr"] for g in opt.param_groups] for name, opt in optimizers.items()}


def _step(optimizers, schedulers):
    for opt in optimizers.values():
        opt.step()  # no gradients: nothing moves, the schedulers see a step
    for scheduler in schedulers.values():
        scheduler.step()


@pytest.mark.parametrize(
    ("schedule", "expected"),
    [
        ("constant", [1.0, 1.0, 1.0, 1.0, 1.0]),
        ("linear", [1.0, 0.8, 0.6, 0.4, 0.2]),
        (
            "cosine",
            [
                1.0,
                0.2 + 0.8 * (1 + math.cos(math.pi / 4)) / 2,
                0.6,
                0.2 + 0.8 * (1 + math.cos(3 * math.pi / 4)) / 2,
                0.2,
            ],
        ),
    ],
)
def test_lr_factor_by_hand(schedule, expected):
    got = [lr_factor(schedule, u, 4, 0.2) for u in range(5)]
    assert got == pytest.approx(expected, abs=1e-12)
    assert lr_factor(schedule, 9, 4, 0.2) == pytest.approx(expected[-1])  # stays at the end


def test_planned_updates_counts_the_loop_s_updates(tiny):
    # TINY: 300 frames in batches of 50, the first update after 100 (tests/control/test_trainer)
    assert planned_updates(tiny()) == 5
    assert planned_updates(tiny("control.updates_per_batch=3")) == 15
    assert planned_updates(tiny("control.batch_size=160")) == 3  # the buffer holds 160 at 200
    assert planned_updates(tiny("control.warmup_frames=1000")) == 0


def test_every_update_uses_the_scheduled_rate_of_every_parameter_group(built):
    cfg, algo, _ = built(
        "gn_maddpg",
        "control.lr_schedule=linear",
        "control.lr_end_factor=0.2",
        "control.embedding.lr=0.001",
        "control.adam_eps=0.001",
    )
    optimizers = build_optimizers(cfg, algo)
    schedulers = build_schedulers(cfg, optimizers)
    base = _rates(optimizers)
    assert base == {"actor": [0.01], "critic": [0.01, 0.001]}  # the GN module's own rate
    assert all(g["eps"] == 0.001 for o in optimizers.values() for g in o.param_groups)
    for u in range(6):  # the rate of update u, and after the last (5) the end factor
        factor = 1 - 0.8 * min(u, 5) / 5
        assert _rates(optimizers) == {
            k: pytest.approx([r * factor for r in v], rel=1e-12) for k, v in base.items()
        }
        _step(optimizers, schedulers)


def test_constant_builds_no_scheduler_and_adam_keeps_its_epsilon(built):
    cfg, algo, _ = built("ddpg")
    optimizers = build_optimizers(cfg, algo)
    assert build_schedulers(cfg, optimizers) == {}
    assert all(g["eps"] == 1e-8 for o in optimizers.values() for g in o.param_groups)


def test_a_restored_schedule_goes_on_from_its_step_with_the_resumed_recipe_s_rates(tiny, tmp_path):
    from marl_gn.control.trainer import build_training

    schedule = ["control.algorithm=ddpg", "control.lr_schedule=cosine", "control.lr_end_factor=0.0"]
    run = build_training(tiny(*schedule), tmp_path)
    for _ in range(2):
        _step(run.optimizers, run.schedulers)
    run.save(elapsed_s=1.0)
    same = build_training(tiny(*schedule), tmp_path)
    same.restore()
    assert _rates(same.optimizers) == _rates(run.optimizers)
    assert {k: s.state_dict() for k, s in same.schedulers.items()} == {
        k: s.state_dict() for k, s in run.schedulers.items()
    }
    faster = build_training(tiny(*schedule, "control.actor_lr=0.02"), tmp_path)
    faster.restore()  # 2 of 5 updates done, at the new actor rate
    assert _rates(faster.optimizers)["actor"] == pytest.approx(
        [0.02 * lr_factor("cosine", 2, 5, 0)]
    )
    _step(faster.optimizers, faster.schedulers)
    rates = _rates(faster.optimizers)
    assert rates["actor"] == pytest.approx([0.02 * lr_factor("cosine", 3, 5, 0)])
    assert rates["critic"][0] == pytest.approx(0.01 * lr_factor("cosine", 3, 5, 0))


def test_rebase_takes_the_current_rates_as_the_base(built):
    cfg, algo, _ = built("ddpg", "control.lr_schedule=linear", "control.lr_end_factor=0.5")
    optimizers = build_optimizers(cfg, algo)
    schedulers = build_schedulers(cfg, optimizers)
    _step(optimizers, schedulers)
    optimizers["actor"].param_groups[0]["lr"] = 1.0
    rebase(schedulers["actor"])
    assert optimizers["actor"].param_groups[0]["lr"] == pytest.approx(1 - 0.5 / 5)
    assert schedulers["actor"].base_lrs == [1.0]
    assert schedulers["actor"].get_last_lr() == [optimizers["actor"].param_groups[0]["lr"]]
