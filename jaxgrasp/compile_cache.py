"""JAX's persistent compilation cache for the ``jaxgrasp`` command: compile once per machine.

A tracking run spends 5-15 s compiling its GA on a 2-core CPU before the first frame; the
compiled programs do not change from run to run, so the command keeps them in the user's
cache folder, and a second run loads them instead (docs/performance.md, "Compilation").
The library itself never calls this: JAX's configuration is the process's, and a library
leaves it to its user.

``JAXGRASP_COMPILE_CACHE``: unset, the default folder (``$XDG_CACHE_HOME/jaxgrasp/jax``,
else ``~/.cache/jaxgrasp/jax``); ``0``, ``off``, ``no`` or ``false``, no cache; anything else,
the folder to use. A cache the user set up for JAX (``JAX_COMPILATION_CACHE_DIR``) is kept.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ENV_VAR", "OFF_VALUES", "cache_dir_from_env", "default_cache_dir", "enable_compile_cache"]

ENV_VAR = "JAXGRASP_COMPILE_CACHE"
#: The values of ``JAXGRASP_COMPILE_CACHE`` that turn the cache off.
OFF_VALUES = frozenset({"0", "off", "no", "false"})
#: Programs that compile faster than this are not worth a file (seconds).
_MIN_COMPILE_SECONDS = 0.5


def default_cache_dir() -> Path:
    """The user's cache folder for jaxgrasp's compiled programs.

    >>> default_cache_dir().parts[-2:]
    ('jaxgrasp', 'jax')
    """
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jaxgrasp" / "jax"


def cache_dir_from_env(environ=os.environ) -> Path | None:
    """The cache folder ``JAXGRASP_COMPILE_CACHE`` asks for, or None when it turns the cache off.

    >>> cache_dir_from_env({"JAXGRASP_COMPILE_CACHE": "off"}) is None
    True
    >>> str(cache_dir_from_env({"JAXGRASP_COMPILE_CACHE": "/tmp/c"}))
    '/tmp/c'
    """
    value = environ.get(ENV_VAR)
    if value is None:
        return default_cache_dir()
    if value.strip().lower() in OFF_VALUES or not value.strip():
        return None
    return Path(value).expanduser()


def enable_compile_cache(folder: Path | None) -> Path | None:
    """Turn on JAX's persistent compilation cache in ``folder`` (None: leave it off).

    Args:
      folder: where compiled programs are kept (created).

    Returns:
      The folder in use: ``folder``, the user's own ``JAX_COMPILATION_CACHE_DIR`` when
      set, or None (off, or the folder cannot be created: the run goes on uncached).
    """
    import jax

    own = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if own:
        return Path(own)
    if folder is None:
        return None
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", _MIN_COMPILE_SECONDS)
    return folder
