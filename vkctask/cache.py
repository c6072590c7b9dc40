"""Where vkctask keeps what it can rebuild (verified stage layouts, compiled native kernels).

``$VKCTASK_CACHE_DIR``, else ``$XDG_CACHE_HOME/vkctask``, else ``~/.cache/vkctask``. Everything
in it can be deleted at any time: it is rebuilt on next use.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV_DIR = "VKCTASK_CACHE_DIR"


def cache_root() -> Path:
    """The cache folder (see the module doc); it may not exist yet."""
    env = os.environ.get(ENV_DIR)
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "vkctask"
