import pytest

from marl_gn.runs import resolve_wandb_mode
from marl_gn.runs import wandb_mode as wm


@pytest.fixture
def no_credentials(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("NETRC", str(tmp_path / "netrc"))
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.delenv("WANDB_MODE", raising=False)
    return tmp_path


def test_auto_without_credentials_is_offline(no_credentials):
    assert not wm.has_wandb_credentials()
    assert resolve_wandb_mode("auto") == "offline"


def test_auto_with_credentials_but_no_network_is_offline(no_credentials, monkeypatch):
    monkeypatch.setenv("WANDB_API_KEY", "x" * 40)
    monkeypatch.setattr(wm, "can_reach", lambda url, timeout=2.0: False)
    assert resolve_wandb_mode("auto") == "offline"


def test_auto_with_credentials_and_network_is_online(no_credentials, monkeypatch):
    (no_credentials / "netrc").write_text("machine api.wandb.ai login user password k\n")
    assert wm.has_wandb_credentials()
    monkeypatch.setattr(wm, "can_reach", lambda url, timeout=2.0: True)
    assert resolve_wandb_mode("auto") == "online"


def test_environment_offline_wins(no_credentials, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    assert resolve_wandb_mode("online") == "offline"


def test_can_reach_fails_fast_on_a_closed_local_port():
    assert wm.can_reach("http://127.0.0.1:9", timeout=0.5) is False


def test_bad_mode():
    with pytest.raises(ValueError, match="auto, online or offline"):
        resolve_wandb_mode("sometimes")
