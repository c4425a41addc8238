"""Names imported on first use (PEP 562): what the package ``__init__`` modules share.

``import jaxgrasp`` then costs neither JAX nor OpenCV, and a layer that needs neither
(``jaxgrasp.results``, ``jaxgrasp.ga.config``) can be used without starting them.
"""
from __future__ import annotations

import importlib
from typing import Callable


def lazy_attributes(package: str, namespace: dict, exports: dict[str, str], modules: tuple = ()
                    ) -> tuple[Callable, Callable]:
    """``__getattr__`` and ``__dir__`` for a package whose names load on first use.

    Args:
      package: the package's ``__name__``.
      namespace: its ``globals()`` (a loaded name is cached there).
      exports: each public name and the submodule (relative, without the dot) it lives in.
      modules: submodules reachable as attributes themselves.

    Returns:
      (``__getattr__``, ``__dir__``) for the package's namespace.
    """

    def __getattr__(name: str):
        if name in exports:
            value = getattr(importlib.import_module(f".{exports[name]}", package), name)
        elif name in modules:
            value = importlib.import_module(f".{name}", package)
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(exports) | set(modules))

    return __getattr__, __dir__
