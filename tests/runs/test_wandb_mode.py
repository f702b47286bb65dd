from urllib.parse import urlparse

import pytest

from marl_gn.errors import ResourceError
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
    monkeypatch.setattr(wm, "can_reach", lambda url, timeout=3.0: False)
    assert resolve_wandb_mode("auto") == "offline"


def test_auto_with_credentials_and_network_is_online(no_credentials, monkeypatch):
    host = urlparse(wm.wandb_base_url()).hostname
    (no_credentials / "netrc").write_text(f"machine {host} login user password k\n")
    assert wm.has_wandb_credentials()
    monkeypatch.setattr(wm, "can_reach", lambda url, timeout=3.0: True)
    assert resolve_wandb_mode("auto") == "online"


def test_environment_offline_wins(no_credentials, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    assert resolve_wandb_mode("online") == "offline"


def test_can_reach_fails_fast_on_a_closed_local_port():
    assert wm.can_reach("http://127.0.0.1:9", timeout=0.5) is False


def test_bad_mode():
    with pytest.raises(ValueError, match="auto, online or offline"):
        resolve_wandb_mode("sometimes")


def test_the_server_is_the_one_the_installed_wandb_uses(no_credentials, monkeypatch):
    from wandb.sdk.lib import urls

    monkeypatch.delenv("WANDB_BASE_URL", raising=False)
    monkeypatch.setenv("WANDB_CONFIG_DIR", str(no_credentials / "wandb"))
    assert wm.wandb_base_url() == urls.DEFAULT_BASE_URL  # not a host of our own choosing
    (no_credentials / "wandb").mkdir()
    (no_credentials / "wandb" / "settings").write_text(
        "[default]\nbase_url = https://wandb.example.org\n"
    )  # what `wandb login --host` writes
    assert wm.wandb_base_url() == "https://wandb.example.org"
    monkeypatch.setenv("WANDB_BASE_URL", "https://other.example.org")
    assert wm.wandb_base_url() == "https://other.example.org"


def test_online_without_an_answer_or_credentials_is_a_one_line_error(no_credentials, monkeypatch):
    monkeypatch.setenv("WANDB_BASE_URL", "http://127.0.0.1:9")  # a closed port: no server
    with pytest.raises(ResourceError, match="no W&B credentials for http://127.0.0.1:9"):
        resolve_wandb_mode("online")
    monkeypatch.setenv("WANDB_API_KEY", "x" * 40)
    with pytest.raises(ResourceError, match="127.0.0.1:9 does not answer within 3 s"):
        resolve_wandb_mode("online")
    assert resolve_wandb_mode("auto") == "offline"
