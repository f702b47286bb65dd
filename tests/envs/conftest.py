"""Shared helpers for the environment tests."""

import importlib.util

import pytest

HAS_VMAS = importlib.util.find_spec("vmas") is not None
requires_vmas = pytest.mark.skipif(not HAS_VMAS, reason="vmas is not installed (optional extra)")

TASKS = (
    "simple_spread",
    "simple_speaker_listener",
    "simple_tag",
    "simple_adversary",
    "simple_push",
)
BACKENDS = (
    "pettingzoo",
    "torch",
    pytest.param("vmas", marks=requires_vmas),
)
