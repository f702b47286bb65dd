"""Choosing W&B's mode without ever waiting on a network that is not there.

The server is the one the installed ``wandb`` will talk to (its default host, a ``wandb login
--host`` settings file, ``WANDB_BASE_URL``): :func:`wandb_base_url`. ``auto`` is online only when
there are credentials for that host and it answers within three seconds
(:data:`REACH_TIMEOUT_S`); ``online`` without them, or without an answer, is a one-line error
instead of a long wait and a traceback.
"""

from __future__ import annotations

import netrc
import os
import pathlib
import socket
from urllib.parse import urlparse

from marl_gn.errors import ResourceError

REACH_TIMEOUT_S = 3.0
"""How long ``auto`` and ``online`` wait for the W&B server to answer."""


def wandb_base_url() -> str:
    """The server URL the installed ``wandb`` uses: ``WANDB_BASE_URL``, else the ``base_url`` of
    its settings file (``WANDB_CONFIG_DIR``, ``~/.config/wandb/settings``), else its default."""
    from wandb.sdk.wandb_settings import Settings  # wandb's own resolution, in wandb's order

    settings = Settings()
    config_dir = os.environ.get("WANDB_CONFIG_DIR")
    path = pathlib.Path(config_dir or "~/.config/wandb").expanduser() / "settings"
    settings.settings_system = str(path)
    settings.update_from_system_settings()
    settings.update_from_env_vars(os.environ.copy())
    return settings.base_url


def has_wandb_credentials(base_url: str | None = None) -> bool:
    """Whether an API key is set (``WANDB_API_KEY``) or stored by ``wandb login`` (netrc) for
    the host of ``base_url`` (default: :func:`wandb_base_url`)."""
    if os.environ.get("WANDB_API_KEY"):
        return True
    host = urlparse(base_url or wandb_base_url()).hostname
    try:
        return netrc.netrc(os.environ.get("NETRC")).authenticators(host or "") is not None
    except (FileNotFoundError, netrc.NetrcParseError, OSError):
        return False


def can_reach(url: str, timeout: float = REACH_TIMEOUT_S) -> bool:
    """Whether a TCP connection to ``url``'s host opens within ``timeout`` seconds."""
    parsed = urlparse(url)
    port = parsed.port or (443 if parsed.scheme == "https" else 80)
    try:
        with socket.create_connection((parsed.hostname, port), timeout=timeout):
            return True
    except OSError:
        return False


def resolve_wandb_mode(requested: str) -> str:
    """``online`` or ``offline`` for a requested mode (``auto``, ``online``, ``offline``).

    ``auto`` is online only when credentials exist and the W&B server answers within
    :data:`REACH_TIMEOUT_S`; ``WANDB_MODE=offline`` in the environment always wins. Offline runs
    are synced later with ``wandb sync RUN_DIR/wandb/offline-run-*``.

    Raises:
        ValueError: An unknown mode.
        ResourceError: ``online`` without credentials, or with a server that does not answer.
    """
    if requested not in ("auto", "online", "offline"):
        raise ValueError(f"W&B mode must be auto, online or offline, got {requested!r}")
    if os.environ.get("WANDB_MODE") in ("offline", "dryrun"):
        return "offline"
    if requested == "offline":
        return requested
    url = wandb_base_url()
    if not has_wandb_credentials(url):
        if requested == "auto":
            return "offline"
        raise ResourceError(
            f"logger.wandb.mode: online, but there are no W&B credentials for {url}: run "
            "`wandb login` or set WANDB_API_KEY, or use mode offline (sync later) or auto"
        )
    if can_reach(url):
        return "online"
    if requested == "auto":
        return "offline"
    raise ResourceError(
        f"logger.wandb.mode: online, but {url} does not answer within {REACH_TIMEOUT_S:g} s: "
        "use mode offline (sync later with `wandb sync`) or auto"
    )
