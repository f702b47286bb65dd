"""The allocator's thresholds: set through glibc's mallopt, never against the user's own."""

import platform

import pytest

from marl_gn.runs import allocator

GLIBC = platform.libc_ver()[0] == "glibc"


@pytest.mark.skipif(not GLIBC, reason="mallopt is glibc's")
def test_the_thresholds_are_set_on_glibc(monkeypatch):
    for name in allocator.USER_SETTINGS:
        monkeypatch.delenv(name, raising=False)
    assert allocator.tune_allocator() is True


def test_the_users_own_malloc_settings_win(monkeypatch):
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "131072")
    assert allocator.tune_allocator() is False


def test_another_c_library_is_left_alone(monkeypatch):
    monkeypatch.setattr(allocator.platform, "libc_ver", lambda: ("musl", ""))
    assert allocator.tune_allocator() is False


def test_setup_runtime_tunes_the_allocator(monkeypatch):
    from marl_gn.config import load_recipe
    from marl_gn.runs import seeding

    calls = []
    monkeypatch.setattr(seeding, "tune_allocator", lambda: calls.append(1) or True)
    seeding.setup_runtime(load_recipe({}, []))
    assert calls == [1]
