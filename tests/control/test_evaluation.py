"""Evaluation: fixed episodes, normalized score 1 for the greedy expert."""

import pytest

from marl_gn.control.evaluation import Evaluator
from marl_gn.envs import GreedySpreadPolicy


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
