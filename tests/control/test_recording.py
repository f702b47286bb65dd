"""Recording evaluation episodes: real mpe2 renders of the deterministic policy."""

import itertools

import numpy as np
import torch

from marl_gn.control.algorithm import build_algorithm
from marl_gn.control.evaluation import Evaluator
from marl_gn.control.recording import EpisodeRecorder
from marl_gn.envs import GreedySpreadPolicy


def moved(frames):
    """Whether each frame differs from the one before it."""
    return [not np.array_equal(a, b) for a, b in itertools.pairwise(frames)]


def test_frames_of_real_episodes_differ_at_every_step(tiny):
    cfg = tiny("env.num_agents=2", "env.max_steps=4")
    recorder = EpisodeRecorder(cfg, episodes=2)
    frames = recorder.record(GreedySpreadPolicy.for_env(recorder.env.base_env))
    assert frames.shape == (2 * (4 + 1), 700, 700, 3) and frames.dtype == np.uint8
    assert len(np.unique(frames[0].reshape(-1, 3), axis=0)) > 2  # agents and landmarks drawn
    # mpe2 moves an agent by its velocity before the force of the action changes it, so the first
    # step from rest leaves every position as it was; every later step moves the agents
    first_steps = [False, True, True, True]
    assert moved(frames) == [*first_steps, True, *first_steps]  # True: a new start


def test_the_gn_policy_is_recorded_deterministically(tiny):
    cfg = tiny("env.num_agents=2", "env.max_steps=4")
    torch.manual_seed(0)
    recorder = EpisodeRecorder(cfg, hidden_size=8)
    algo = build_algorithm(cfg, recorder.env)  # gn_maddpg: carries the hidden graph
    frames = recorder.record(algo.policy)
    assert frames.shape == (4 + 1, 700, 700, 3) and any(moved(frames))
    assert np.array_equal(recorder.record(algo.policy), frames)  # no noise, same start


def test_recorded_episode_k_starts_where_evaluation_episode_k_does(tiny):
    cfg = tiny("env.num_agents=2", "env.max_steps=2")
    recorder = EpisodeRecorder(cfg, episodes=2)
    frames = recorder.record(lambda td: td.set(("agents", "action"), torch.zeros(1, 2, 5)))
    evaluation = Evaluator(cfg, episodes=2).env
    evaluation.set_seed(cfg.control.eval.seed)
    evaluation.reset()
    assert np.array_equal(frames[0], evaluation.base_env.render(0))
    assert np.array_equal(frames[3], evaluation.base_env.render(1))
    assert np.array_equal(frames[0], frames[2])  # zero action: nobody moves
