"""Evaluation: fixed episodes, normalized score 1 for the greedy expert."""

import pytest
import torch

from marl_gn.control.evaluation import Evaluator
from marl_gn.envs import SCRIPTED_REFERENCES, GreedySpreadPolicy


def test_greedy_expert_scores_one_on_the_same_fixed_episodes(tiny):
    ev = Evaluator(tiny())
    greedy = GreedySpreadPolicy.for_env(ev.env.base_env)
    first, second = ev.evaluate(greedy), ev.evaluate(greedy)
    assert first == second
    assert first["eval/normalized_score"] == pytest.approx(1.0)
    assert ev.reference["greedy"] > ev.reference["random"]
    assert {"eval/return", "eval/collisions", "eval/min_dist_sum"} <= set(first)


def test_evaluates_at_another_number_of_agents(tiny):
    ev = Evaluator(tiny(), num_agents=5, episodes=3)
    assert ev.env.base_env.group_map["agents"] == list(range(5))
    assert ev.env.batch_size == (3,)


def test_reference_returns_do_not_depend_on_the_random_state(tiny):
    import torch

    torch.manual_seed(1)
    first = Evaluator(tiny()).reference
    torch.manual_seed(2)
    assert Evaluator(tiny()).reference == first


def _start_positions(env, seed):
    env.set_seed(seed)
    td = env.reset()
    return [p for p in td["agents", "node_state"][..., 2:4].flatten(1)]


def test_training_batches_never_start_from_an_evaluation_episode(tiny):
    """Training seeds lie above 2**40, evaluation seeds below: disjoint for every seed and batch,
    checked over many of both, and on the real start states of the case that once collided
    (run seed 1, 8 environments, batches 0-2 against 20 evaluation episodes)."""
    from marl_gn.config.checks import TRAINING_SEEDS
    from marl_gn.control.builders import build_env
    from marl_gn.control.training import batch_seed as _batch_seed

    eval_seeds = set(range(1_000_000, 1_000_000 + 1000))
    train_seeds = {
        _batch_seed(seed, batch, num_envs) + k
        for seed in range(200)
        for batch in (0, 1, 2, 7, 10_000, 2**20)
        for num_envs in (1, 8, 32)
        for k in range(num_envs)
    }
    assert not eval_seeds & train_seeds and min(train_seeds) >= TRAINING_SEEDS
    # distinct (seed, batch, environment) -> distinct seeds
    seen = {}
    for seed in range(50):
        for batch in range(40):
            for k in range(8):
                s = _batch_seed(seed, batch, 8) + k
                assert seen.setdefault(s, (seed, batch, k)) == (seed, batch, k)

    cfg = tiny("seed=1", "env.num_envs=8", "control.frames_per_batch=200")
    env = build_env(cfg)
    evaluation = {
        tuple(p.tolist()) for p in _start_positions(build_env(cfg, num_envs=20), 1_000_000)
    }
    for batch in range(3):
        starts = _start_positions(env, _batch_seed(1, batch, 8))
        assert not evaluation & {tuple(p.tolist()) for p in starts}


def test_an_evaluation_seed_that_reaches_the_training_seeds_is_refused(tiny):
    from marl_gn.config import RecipeError, check_control

    with pytest.raises(RecipeError, match="control.eval.seed"):
        check_control(tiny(f"control.eval.seed={2**40 - 1}"))
    near = f"control.eval.seed={2**40 - 10}"  # room for the 2 periodic episodes, not 20 final
    with pytest.raises(RecipeError, match=r"control\.eval\.final_episodes = 1099511627756"):
        check_control(tiny(near, "control.eval.final_episodes=20"))
    check_control(tiny(near, "control.eval.final_episodes=0"))


def test_the_final_evaluation_starts_with_the_periodic_episodes(tiny):
    from marl_gn.control.builders import build_env

    cfg = tiny()
    periodic = _start_positions(build_env(cfg, num_envs=2), cfg.control.eval.seed)
    final = _start_positions(build_env(cfg, num_envs=5), cfg.control.eval.seed)
    assert all(torch.equal(a, b) for a, b in zip(periodic, final[:2], strict=True))


def test_the_scripted_references_are_scored_once_between_random_and_greedy(tiny):
    ev = Evaluator(tiny("control.eval.episodes=4"))
    assert set(ev.reference) == {"random", "greedy", "nearest_landmark", "unclaimed_landmark"}
    out = ev.evaluate(GreedySpreadPolicy.for_env(ev.env.base_env))
    for name in ("nearest_landmark", "unclaimed_landmark"):
        score = (ev.reference[name] - ev.reference["random"]) / (
            ev.reference["greedy"] - ev.reference["random"]
        )
        assert out[f"eval/reference/{name}"] == pytest.approx(score)


@pytest.mark.skipif(
    __import__("importlib").util.find_spec("vmas") is None, reason="vmas is not installed"
)
def test_evaluating_on_vmas_does_not_change_the_training_episodes_that_follow(tiny):
    """VMAS seeds torch's global generator at a seeded reset; evaluation must not leak into it."""
    import torch

    from marl_gn.control.builders import build_env
    from marl_gn.envs import RandomPolicy

    cfg = tiny("env.backend=vmas", "env.num_envs=4", "control.frames_per_batch=100")

    def training_starts(evaluate: bool) -> torch.Tensor:
        torch.manual_seed(0)
        env = build_env(cfg)
        evaluator = Evaluator(cfg)
        env.rollout(25, RandomPolicy(env.action_spec), break_when_any_done=False)
        if evaluate:
            evaluator.evaluate(RandomPolicy(evaluator.env.action_spec))
        nxt = env.rollout(25, RandomPolicy(env.action_spec), break_when_any_done=False)
        return nxt["agents", "node_state"]

    assert torch.equal(training_starts(False), training_starts(True))


def _recorded_builds(monkeypatch):
    """The ``num_envs`` of every environment the evaluator builds."""
    from marl_gn.control import evaluation

    sizes, real = [], evaluation.build_env

    def build(cfg, **kwargs):
        sizes.append(kwargs["num_envs"])
        return real(cfg, **kwargs)

    monkeypatch.setattr(evaluation, "build_env", build)
    return sizes


def test_k_episodes_in_chunks_give_the_results_of_one_batch(tiny, monkeypatch):
    """The same episodes in chunks: the scripted policies' returns and scores equal one batch's
    up to float rounding (weighted chunk means), and no environment has more than a chunk's
    episodes; the random reference draws per chunk (seeded with its first episode)."""
    sizes = _recorded_builds(monkeypatch)
    cfg = tiny("control.eval.episodes=6")
    whole = Evaluator(cfg, chunk_size=6)
    assert sizes == [6]
    chunked = Evaluator(cfg, chunk_size=4)
    assert sizes[1:] == [4, 2]  # never more than 4 environments, each size built once
    for name in ("greedy", *SCRIPTED_REFERENCES):
        assert chunked.reference[name] == pytest.approx(whole.reference[name], rel=1e-6)
    assert Evaluator(cfg, chunk_size=1).reference["greedy"] == pytest.approx(
        whole.reference["greedy"], rel=1e-6
    )
    for policy in (GreedySpreadPolicy, SCRIPTED_REFERENCES["nearest_landmark"]):
        scripted = policy.for_env(whole.env.base_env)
        one, parts = whole.evaluate(scripted), chunked.evaluate(scripted)
        assert list(parts) == list(one)
        returns = [k for k in one if k.startswith("eval/return") or k.startswith("eval/min")]
        assert returns and all(parts[k] == pytest.approx(one[k], rel=1e-6) for k in returns)
    assert sizes[1:] == [4, 2, 1]  # evaluating builds nothing more


def test_one_chunk_is_the_evaluation_it_always_was(tiny):
    """Up to one chunk the random reference is the global generator's, seeded with eval.seed,
    on one batch of K episodes: what earlier runs' normalized scores were computed against."""
    from marl_gn.envs import RandomPolicy

    cfg = tiny("control.eval.episodes=5")
    ev = Evaluator(cfg)
    with torch.random.fork_rng():
        torch.manual_seed(cfg.control.eval.seed)
        ev.env.set_seed(cfg.control.eval.seed)
        with torch.no_grad():
            td = ev.env.rollout(cfg.env.max_steps, RandomPolicy(ev.env.base_env.action_spec))
    by_hand = float(td[..., -1].get(("next", "agents", "episode_reward")).mean())
    assert ev.reference["random"] == by_hand


def test_a_learned_policy_in_chunks_agrees_to_float32_rounding(built):
    """A matrix product may round differently at another batch size, so a network's actions
    and Q agree to float32 rounding, not bit for bit, on the same episodes (the scores against
    the random reference, which draws per chunk, are left out)."""
    from marl_gn.control.diagnostics import critic_values

    cfg, algo, _ = built("gn_maddpg", "control.eval.episodes=5")
    hidden = algo.embedding.hidden_size
    whole = Evaluator(cfg, hidden_size=hidden).evaluate(algo.policy, critics=critic_values(algo))
    chunked = Evaluator(cfg, hidden_size=hidden, chunk_size=2)
    out = chunked.evaluate(algo.policy, critics=critic_values(algo))
    assert list(out) == list(whole)  # the same keys, in the same order
    same = [k for k in whole if "normalized_score" not in k and "/reference/" not in k]
    assert len(same) > 5 and any(k.endswith("/q") for k in same)
    assert {k: out[k] for k in same} == pytest.approx(
        {k: whole[k] for k in same}, rel=1e-5, abs=1e-6
    )


def test_an_evaluation_of_a_trillion_episodes_holds_one_chunk_at_a_time(tiny, monkeypatch):
    class Enough(Exception):
        pass

    sizes, starts, real = _recorded_builds(monkeypatch), [], Evaluator._rollout

    def rollout(self, policy, start, env):
        if len(starts) == 3:
            raise Enough
        starts.append(start)
        return real(self, policy, start, env)

    monkeypatch.setattr(Evaluator, "_rollout", rollout)
    with pytest.raises(Enough):  # the memory check passes: one chunk, whatever K
        Evaluator(tiny(), episodes=10**12, chunk_size=4)
    assert sizes == [4] and starts == [0, 4, 8]


def test_long_evaluations_show_their_progress(tiny, capsys):
    Evaluator(tiny("control.eval.episodes=4"), chunk_size=2, progress=True)
    err = capsys.readouterr().err
    assert "reference random" in err and "reference greedy" in err and "episode" in err
    Evaluator(tiny("control.eval.episodes=4"), progress=True)  # one chunk: nothing to show
    assert capsys.readouterr().err == ""
