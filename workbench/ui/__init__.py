"""The browser workbench (viser): the only package that imports viser.

Layers, each importing only those above it: ``state``, ``library``, ``panels``, ``waves`` (no viser;
with ``session``, ``worker``, ``cellscene``, ``draw``), then ``controls``, ``scene``, ``animator``
(viser), then ``app``, which wires them and which nothing in ``ui`` imports. ``ui`` may import the
core (params, part, plan, export), robot and sim; none of them may import ``ui``.
``serve`` and ``WorkbenchApp`` are loaded lazily, so importing ``workbench.ui`` stays cheap.
"""

from __future__ import annotations

from typing import Any

__all__ = ["WorkbenchApp", "serve"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from workbench.ui import app

        return getattr(app, name)
    raise AttributeError(f"module 'workbench.ui' has no attribute {name!r}")
