"""Checks of the public entry points' arguments: a wrong type or shape raises an error that
names the function, the argument, what it expected, what it got, and how to build the
right one.

    solve: boundary must be a jaxgrasp.Boundary (build one with Boundary.from_points(points_mm)), got numpy.ndarray
    solve: config must be a GAConfig, got dict (GAConfig(**d) builds one)

A wrong type raises ``TypeError``; the right type with the wrong shape (a batch where one
boundary is expected, indices not (..., 4)) raises ``ValueError``. The checks read types
and shapes only, on the host, when a function is entered: a traced argument passes them,
and under ``jit`` they run once, while tracing, so compiled code never contains them.
Nothing here imports JAX (``jaxgrasp.ga.config`` uses it and starts no JAX).
"""
from __future__ import annotations

import os

import numpy as np

__all__ = ["check_boundary", "check_config", "check_indices", "check_kernel", "check_type", "is_frame_boundary",
           "type_name", "wrong_type"]


def type_name(value) -> str:
    """The name of a value's type as a user writes it: ``dict``, ``numpy.ndarray``,
    ``jax.Array``, ``jaxgrasp.Boundary``.

    >>> type_name({}), type_name(np.zeros(2)), type_name(None)
    ('dict', 'numpy.ndarray', 'NoneType')
    """
    kind = type(value)
    module = kind.__module__ or ""
    root = module.split(".")[0]
    if module == "builtins":
        return kind.__qualname__
    if root in ("jax", "jaxlib") and hasattr(value, "shape") and hasattr(value, "dtype"):
        return "jax.Array"  # (the concrete classes live in jaxlib's private modules)
    return f"{root}.{kind.__qualname__}" if root else kind.__qualname__


def is_frame_boundary(value) -> bool:
    """Whether ``value`` is a ``vision.FrameBoundary`` (a frame's result, which holds a
    ``Boundary``), without importing the vision layer."""
    return type(value).__name__ == "FrameBoundary" and hasattr(value, "boundary") and hasattr(value, "status")


def wrong_type(where: str, name: str, value, what: str, hint: str | None = None) -> str:
    """The message ``"{where}: {name} must be {what}, got {type} ({hint})"``."""
    if hint is None and is_frame_boundary(value):
        hint = "a vision frame's result: pass its .boundary (None when the frame failed: check .ok)"
    return f"{where}: {name} must be {what}, got {type_name(value)}" + (f" ({hint})" if hint else "")


def check_type(where: str, name: str, value, expected, *, what: str | None = None, hint: str | None = None) -> None:
    """Raise a ``TypeError`` naming ``where`` unless ``isinstance(value, expected)``.

    Args:
      where: the public function checked (the first word of the message).
      name: the argument's name.
      value: its value.
      expected: a class or a tuple of classes.
      what: how to say what was expected (default "a <class name>").
      hint: how to build the right value, or None.
    """
    if not isinstance(value, expected):
        if what is None:
            names = [c.__name__ for c in (expected if isinstance(expected, tuple) else (expected,))]
            what = "a " + " or a ".join(names)
        raise TypeError(wrong_type(where, name, value, what, hint))


def check_config(where: str, name: str, value, cls) -> None:
    """Raise a ``TypeError`` unless ``value`` is a ``cls`` (``GAConfig``, ``TrackConfig``,
    ``RefineConfig``, ...), saying how to build one from what was given.

    >>> from jaxgrasp.ga.config import GAConfig
    >>> check_config("solve", "config", {"stall_generations": 50}, GAConfig)
    Traceback (most recent call last):
    TypeError: solve: config must be a GAConfig, got dict (GAConfig(**d) builds one)
    """
    if isinstance(value, cls):
        return
    c = cls.__name__
    hint = None
    if isinstance(value, dict):
        hint = f"{c}(**d) builds one"
    elif isinstance(value, (str, os.PathLike)) and hasattr(cls, "from_toml"):
        hint = f"{c}.from_toml(path) reads a TOML file, jaxgrasp.load_config(name) a shipped one"
    elif isinstance(value, tuple) and any(isinstance(v, cls) for v in value):
        hint = f"jaxgrasp.load_config returns (ga, tracking, source): pass the {c}"
    raise TypeError(wrong_type(where, name, value, f"a {c}", hint))


#: What a boundary argument must be, by the number of dimensions of its ``points``.
_BOUNDARY_KINDS = {
    (2,): ("a jaxgrasp.Boundary (build one with Boundary.from_points(points_mm))", "one unbatched Boundary"),
    (3,): ("a batched jaxgrasp.Boundary (pad_boundaries([points_mm, ...]) builds one)",
           "a batched Boundary with one leading frame axis (pad_boundaries builds one)"),
    (3, 4): (("a jaxgrasp.Boundary batch with leading axes (T,) or (S, T) (pad_boundaries(..., shape=(S, T)) or "
              "SyntheticSuite.sequence_boundaries() builds one)"),
             "a Boundary batch with leading axes (T,) or (S, T)"),
}


def check_boundary(where: str, value, ndim: tuple = (2,), *, name: str = "boundary", hint: str | None = None,
                   scalars: bool = False) -> None:
    """Raise unless ``value`` is a ``Boundary`` whose ``points`` have ``ndim`` dimensions:
    (2,) one boundary, (3,) a batch (F,), (3, 4) sequences (T,) or (S, T).

    Args:
      where: the public function checked.
      value: the argument.
      ndim: the accepted numbers of dimensions of ``value.points``.
      name: the argument's name.
      hint: what to do when the shape is wrong (e.g. "use solve_batch").
      scalars: a ``contacts.BoundaryScalars`` is accepted too (kernels on gathered contacts).

    Raises:
      TypeError: for another type; ValueError: for a Boundary of another shape.
    """
    from .boundary import Boundary  # (boundary.py imports this module)

    if scalars:
        from .contacts import BoundaryScalars

        if isinstance(value, BoundaryScalars):
            return
    what, shaped = _BOUNDARY_KINDS[tuple(ndim)]
    if not isinstance(value, Boundary):
        raise TypeError(wrong_type(where, name, value, what))
    got = len(getattr(value.points, "shape", ()))
    if got in ndim:
        return
    lead = tuple(value.points.shape[:-2])
    found = "one unbatched Boundary" if got == 2 else f"a batch of shape {lead}"
    raise ValueError(f"{where}: {name} must be {shaped}, got {found}" + (f" ({hint})" if hint else ""))


def check_indices(where: str, indices, name: str = "indices") -> None:
    """Raise a ``ValueError`` unless ``indices`` has shape (..., 4) (four contacts)."""
    shape = tuple(np.shape(indices))
    if shape[-1:] != (4,):
        raise ValueError(f"{where}: {name} must have shape (..., 4) (four contacts' point indices), got {shape}")


def check_kernel(where: str, boundary, indices) -> None:
    """The arguments of a kernel ``(boundary, indices)``: one unbatched ``Boundary`` (vmap
    the kernel over a batch) and indices (..., 4)."""
    check_boundary(where, boundary, (2,), hint="vmap the kernel over a batch")
    check_indices(where, indices)
