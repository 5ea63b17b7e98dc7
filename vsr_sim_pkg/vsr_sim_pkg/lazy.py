"""Lazy top-level exports: ``from vsr_sim_pkg import BatchWorld`` without importing everything.

A package's ``__init__`` names its public API as ``{name: module}``; the module is imported on
first use of a name (PEP 562 module ``__getattr__``). So ``import vsr_sim_pkg`` stays cheap for
the CLI and the nodes (no numba, no matplotlib), while a researcher gets one flat namespace.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(
    package: str, api: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package`` exporting each name of ``api`` from its
    module (relative to ``package``); an unknown name raises the usual AttributeError."""

    def __getattr__(name: str) -> Any:  # noqa: N807 (PEP 562 names it)
        module = api.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def __dir__() -> list[str]:  # noqa: N807
        return sorted(api)

    return __getattr__, __dir__
