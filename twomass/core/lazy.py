"""Package attributes loaded when first used (PEP 562): a package's ``__getattr__`` and ``__dir__``."""

from __future__ import annotations

import importlib


def lazy_attributes(package: str, table: dict[str, str], namespace: dict):
    """``(__getattr__, __dir__)`` for ``package`` whose names in ``table`` (name -> module,
    relative to the package) load on first use and are then kept in ``namespace`` (the package's
    ``globals()``)."""

    def __getattr__(name: str):
        if name in table:
            value = getattr(importlib.import_module(f".{table[name]}", package), name)
            namespace[name] = value  # once
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(namespace) | set(table))

    return __getattr__, __dir__
