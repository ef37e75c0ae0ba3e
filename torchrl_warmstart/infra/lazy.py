"""Packages whose public names are imported on first use.

A package ``__init__`` that imported its modules eagerly made every module below it as
slow to import as the slowest of its siblings: ``python -m torchrl_warmstart.tracks
--help`` imported torch, TorchRL and the compiled kernels because
``torchrl_warmstart.problems`` imported ``problems.base``. With :func:`lazy_package` an
``__init__`` names where each public name lives and imports nothing until one is used;
``from package import name``, ``package.name`` and ``package.submodule`` work as before.

A public name that is also a submodule's name (``learning.finetune``, the function, in
the module ``learning/finetune.py``) stays the public name when the submodule is imported
first, as it did with the eager imports.

Examples:
    >>> import sys, types
    >>> sys.modules["demo_pkg"] = types.ModuleType("demo_pkg")
    >>> lazy_package("demo_pkg", {"dumps": "json"})
    >>> import demo_pkg
    >>> demo_pkg.dumps([1])
    '[1]'
    >>> "dumps" in dir(demo_pkg)
    True
    >>> demo_pkg.nothing
    Traceback (most recent call last):
    ...
    AttributeError: module 'demo_pkg' has no attribute 'nothing'
    >>> del sys.modules["demo_pkg"]
"""
from __future__ import annotations

import importlib
import sys
import types
from typing import Any, Mapping

__all__ = ["lazy_package"]

_PUBLIC_KEY = "__lazy_public__"


class _LazyPackage(types.ModuleType):
    """A package module whose public names are imported on first access."""

    def __getattr__(self, name: str) -> Any:
        public: Mapping[str, str] = self.__dict__.get(_PUBLIC_KEY, {})
        missing = AttributeError(f"module {self.__name__!r} has no attribute {name!r}")
        module = public.get(name)
        if module is not None:
            value = getattr(importlib.import_module(module), name)
        elif name.startswith("__") or "__path__" not in self.__dict__:
            raise missing  # a dunder (``__wrapped__``) or no package: never a submodule
        else:
            try:
                value = importlib.import_module(f"{self.__name__}.{name}")
            except ModuleNotFoundError as err:
                if err.name != f"{self.__name__}.{name}":
                    raise
                raise missing from None
        self.__dict__[name] = value
        return value

    def __setattr__(self, name: str, value: Any) -> None:
        # the import system sets ``package.<submodule>`` after importing a submodule: a
        # public name defined in a submodule of the same name keeps its public value
        public: Mapping[str, str] = self.__dict__.get(_PUBLIC_KEY, {})
        if isinstance(value, types.ModuleType) and public.get(name) == value.__name__:
            value = getattr(value, name)
        super().__setattr__(name, value)

    def __dir__(self) -> list[str]:
        return sorted(set(self.__dict__) | set(self.__dict__.get(_PUBLIC_KEY, {})))


def lazy_package(package: str, public: Mapping[str, str]) -> None:
    """Makes ``package`` (its ``__name__``, from its ``__init__``) import each name of
    ``public`` from its module on first access.

    Args:
        package: the package's ``__name__``.
        public: public name -> the module that defines it.
    """
    module = sys.modules[package]
    module.__dict__[_PUBLIC_KEY] = dict(public)
    module.__class__ = _LazyPackage
