"""Package attributes imported on first use (PEP 562), so that importing a package is cheap.

A package ``__init__`` lists its public names and the module of each; importing the package
imports none of them (not even torch), and the first access of a name imports its module::

    __getattr__, __dir__ = lazy_exports(__name__, {"KinePose": ".ik.fitter"}, __all__)
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(package: str, exports: Mapping[str, str], public: Iterable[str] = (),
                 subpackages: Iterable[str] = (), moved: Mapping[str, str] | None = None
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The ``__getattr__`` and ``__dir__`` of ``package``.

    Args:
        package: The package's ``__name__``.
        exports: public name -> module defining it (relative to ``package``, e.g. ``".bvh"``).
        public: The package's ``__all__`` (each must be in ``exports``).
        subpackages: Submodules reachable as attributes (``kinepose_torch.io``).
        moved: Former names -> the subpackage that holds them now: their ``AttributeError``
            names the new place (``kinepose_torch.eval.mpjas``).
    Raises:
        ValueError: a public name without a module.
    """
    subs = tuple(subpackages)
    names = tuple(public)
    missing = [n for n in names if n not in exports]
    if missing:
        raise ValueError(f"{package}: public names without a module: {missing}")

    def getattr_(name: str) -> Any:
        if name in exports:
            value = getattr(importlib.import_module(exports[name], package), name)
        elif name in subs:
            value = importlib.import_module(f".{name}", package)
        elif moved and name in moved:
            raise AttributeError(f"module {package!r} has no attribute {name!r}: it moved to "
                                 f"{package}.{moved[name]}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)  # later accesses skip this function
        return value

    def dir_() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(names) | set(subs))

    return getattr_, dir_
