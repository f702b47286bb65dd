"""Choosing W&B's mode without ever waiting on a network that is not there."""

from __future__ import annotations

import netrc
import os
import socket
from urllib.parse import urlparse

DEFAULT_BASE_URL = "https://api.wandb.ai"


def has_wandb_credentials() -> bool:
    """Whether an API key is set (``WANDB_API_KEY``) or stored by ``wandb login`` (netrc)."""
    if os.environ.get("WANDB_API_KEY"):
        return True
    host = urlparse(os.environ.get("WANDB_BASE_URL", DEFAULT_BASE_URL)).hostname
    try:
        return netrc.netrc(os.environ.get("NETRC")).authenticators(host or "") is not None
    except (FileNotFoundError, netrc.NetrcParseError, OSError):
        return False


def can_reach(url: str, timeout: float = 2.0) -> bool:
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

    ``auto`` is online only when credentials exist and the W&B server answers within two
    seconds; ``WANDB_MODE=offline`` in the environment always wins. Offline runs are synced later
    with ``wandb sync RUN_DIR/wandb/offline-run-*``.
    """
    if requested not in ("auto", "online", "offline"):
        raise ValueError(f"W&B mode must be auto, online or offline, got {requested!r}")
    if os.environ.get("WANDB_MODE") in ("offline", "dryrun"):
        return "offline"
    if requested != "auto":
        return requested
    if not has_wandb_credentials():
        return "offline"
    return "online" if can_reach(os.environ.get("WANDB_BASE_URL", DEFAULT_BASE_URL)) else "offline"
