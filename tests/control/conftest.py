"""Tiny recipes and batches for the control tests (CPU, seconds each)."""

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

import commandline
from commandline import overridden
from marl_gn.config import load_recipe
from marl_gn.control.algorithm import build_algorithm
from marl_gn.control.builders import build_env
from marl_gn.envs import RandomPolicy
from marl_gn.modules import gn_hidden_primer

TINY = overridden(commandline.TINY, ["control.total_frames=300", "control.updates_per_batch=1"])


def tiny_recipe(*overrides):
    """The spread_paper recipe (the quickstart before issue 22), a few seconds of training."""
    return load_recipe("spread_paper", overridden(TINY, overrides))


@pytest.fixture
def tiny():
    return tiny_recipe


def random_batch(cfg, algo, frames=100):
    """Transitions from the random policy, with the GN hidden graph when the algorithm has one."""
    return random_rollout(cfg, algo, frames).reshape(-1)


def random_rollout(cfg, algo, frames=100):
    """:func:`random_batch` as collected, ``[env, time]``."""
    env = build_env(cfg)
    if algo.embedding is not None:
        env.append_transform(gn_hidden_primer(algo.groups, algo.embedding.hidden_size, 2))
    policy = RandomPolicy(env.action_spec)
    if algo.embedding is not None:
        from tensordict.nn import TensorDictSequential

        steps = (policy, algo.embedding) if algo.embedding.with_action else (algo.embedding, policy)
        policy = TensorDictSequential(*steps)  # an embedding on actions runs after them
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        return env.rollout(frames // 2, policy, break_when_any_done=False)


@pytest.fixture
def rollout():
    return random_rollout


@pytest.fixture
def built():
    def make(algorithm, *overrides):
        torch.manual_seed(0)
        cfg = tiny_recipe(f"control.algorithm={algorithm}", *overrides)
        algo = build_algorithm(cfg, build_env(cfg))
        return cfg, algo, random_batch(cfg, algo)

    return make


def predictor_checkpoint(path, *, target="state", stats=True, seed=0):
    """A tiny GN predictor checkpoint as ``marl-gn predict`` writes one, and its data.

    An untrained GN module (state predictor ``[s, a] -> 4`` or action predictor ``s -> 5``),
    its meta (target, a ``scale`` of the state change) and, with ``stats``, the statistics of E
    over the data: 4 random-policy episodes of simple_spread with 3 agents (25 steps).
    """
    from marl_gn.envs import make_env
    from marl_gn.graph.checkpoint import save_predictor
    from marl_gn.prediction import Predictor, collect_trajectories, make_data_policy, model_kwargs
    from marl_gn.prediction.train import PredictionSetup, embedding_meta

    torch.manual_seed(seed)
    env = make_env("simple_spread", num_agents=3, num_envs=4, max_steps=25, seed=seed)
    data = collect_trajectories(env, make_data_policy("random", env))
    sizes = (9, 4) if target == "state" else (4, 5)
    setup = PredictionSetup(target, "node_state", 3, *sizes)
    kwargs = model_kwargs("gn", num_agents=3, in_features=sizes[0], out_features=sizes[1])
    predictor = Predictor("gn", kwargs)
    scale = (data.next_state - data.state).std(dim=(0, 1, 2)).clamp_min(1e-6)
    meta = {"target": target, "scale": scale.tolist()}
    if stats:
        meta.update(embedding_meta(predictor, setup, data))
    save_predictor(path, predictor.net, model_name="gn", model_kwargs=kwargs, meta=meta)
    return path, data


@pytest.fixture
def tiny_predictor():
    return predictor_checkpoint
