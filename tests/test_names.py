"""Every name list has one source per side: the recipe schema's ``Literal`` and the registry of
the layer that implements the names. This test checks every pair, so that a name added on one
side only fails here, not in a user's run."""

from __future__ import annotations

import typing

import pytest

from marl_gn.config import schema
from marl_gn.config.control import ControlConfig, EmbeddingConfig, ExplorationConfig
from marl_gn.config.predict import PredictConfig, PredictModelConfig
from marl_gn.envs.tasks import BACKENDS, TASKS
from marl_gn.graph.block import AGGREGATIONS
from marl_gn.graph.checkpoint import GRAPH_MODELS
from marl_gn.modules.critic import CRITIC_VIEWS
from marl_gn.modules.embedding_norm import EMBEDDING_NORMS
from marl_gn.modules.exploration import EXPLORATION_KINDS
from marl_gn.modules.gn_model import EMBEDDING_MODES
from marl_gn.prediction.data import POLICIES
from marl_gn.prediction.models import MODEL_NAMES, PREDICTOR_MODELS
from marl_gn.prediction.rollout import PROTOCOLS


def allowed(section: type, name: str) -> set[str]:
    """The names a schema field's ``Literal`` allows (inside ``list[...]`` too)."""
    hint = typing.get_type_hints(section)[name]
    while typing.get_origin(hint) is list:
        (hint,) = typing.get_args(hint)
    if type(None) in typing.get_args(hint):  # Literal[...] | None: null is the default's
        (hint,) = [a for a in typing.get_args(hint) if a is not type(None)]
    assert typing.get_origin(hint) is typing.Literal, f"{section.__name__}.{name}: not a Literal"
    return set(typing.get_args(hint))


PAIRS = [
    ("env.task", schema.EnvConfig, "task", TASKS),
    ("env.backend", schema.EnvConfig, "backend", BACKENDS),
    ("control.embedding.mode", EmbeddingConfig, "mode", EMBEDDING_MODES),
    ("control.embedding.normalize", EmbeddingConfig, "normalize", EMBEDDING_NORMS),
    ("control.exploration.kind", ExplorationConfig, "kind", EXPLORATION_KINDS),
    ("predict.model.name", PredictModelConfig, "name", GRAPH_MODELS),
    ("predict.model.aggregation", PredictModelConfig, "aggregation", AGGREGATIONS),
    ("predict.policy", PredictConfig, "policy", POLICIES),
    ("predict.train_protocol", PredictConfig, "train_protocol", PROTOCOLS),
]


@pytest.mark.parametrize(("key", "section", "name", "registry"), PAIRS, ids=[p[0] for p in PAIRS])
def test_schema_names_are_the_implemented_names(key, section, name, registry):
    assert allowed(section, name) == set(registry), key


def test_algorithm_names_are_the_declarations_and_their_views_are_implemented():
    """``control.algorithm`` takes the registry of declarations itself (a registered algorithm
    is a valid recipe value), and every declaration names an implemented critic view."""
    from dataclasses import fields

    from marl_gn.config.algorithms import ALGORITHMS

    (field,) = [f for f in fields(ControlConfig) if f.name == "algorithm"]
    assert field.metadata["choices"] is ALGORITHMS
    assert {"ddpg", "maddpg", "gn_maddpg"} <= set(ALGORITHMS)
    for name, spec in ALGORITHMS.items():
        assert spec.name == name and spec.critic_view in CRITIC_VIEWS, name


def test_the_prediction_layer_keeps_no_list_of_its_own():
    assert PREDICTOR_MODELS is GRAPH_MODELS and set(MODEL_NAMES) == set(GRAPH_MODELS)


def test_actor_updates():
    from marl_gn.control.losses import ACTOR_UPDATES

    assert allowed(ControlConfig, "actor_update") == set(ACTOR_UPDATES)


def test_embedding_inputs():
    from marl_gn.modules.gn_model import EMBEDDING_INPUTS

    assert allowed(EmbeddingConfig, "inputs") == set(EMBEDDING_INPUTS)


def test_action_forms():
    from marl_gn.modules.actor import ACTION_FORMS

    assert allowed(ControlConfig, "action") == set(ACTION_FORMS)
