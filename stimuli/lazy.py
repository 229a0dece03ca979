"""Public names imported on first use (PEP 562), so that light modules can be imported without heavy ones.

A package's ``__init__`` lists which of its modules holds each public name and installs the module-level
``__getattr__`` and ``__dir__`` this makes::

    __getattr__, __dir__ = lazy_exports(__name__, {"FaceRenderer": ".renderer", "VIEWS": ".camera"})
"""

from __future__ import annotations

import importlib
import sys
from typing import Callable, Mapping

__all__ = ["lazy_exports"]


def lazy_exports(package: str, exports: Mapping[str, str]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for ``package`` whose names in ``exports`` (name -> relative module) load on
    first use and are then cached in the package's namespace."""
    def __getattr__(name: str):
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(exports[name], package), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__
