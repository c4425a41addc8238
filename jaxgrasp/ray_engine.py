"""Ray as an engine past one machine: start or join a Ray instance, and map a function over
small tasks as Ray tasks, yielding each result as it finishes.

``jaxgrasp sweep --ray`` maps the sweep's chunks and ``jaxgrasp track --ray`` the
recordings through :func:`ray_map`; everything else about a run (its files, its resume,
its summary) stays in this process, the driver. Needs the ``ray`` extra
(``pip install 'jaxgrasp[ray]'``).

- **No address**: a local Ray instance is started for the run and stopped after it, bound
  to 127.0.0.1, without its dashboard, with Ray's usage statistics off (nothing leaves the
  machine).
- **An address** (``HOST:PORT`` of a running cluster's head, or ``auto``): the run joins
  that cluster (``ray start --head`` on one machine, ``ray start --address HOST:PORT`` on
  the others; see the README).

Every task asks for ``cpus_per_task`` CPUs (default: all of the driver's cores): JAX runs
one compiled call over all of a machine's cores, so on a one-machine Ray instance one task
runs at a time, and on a cluster one per machine of that size. Workers share the
driver's compilation cache folder (``JAXGRASP_COMPILE_CACHE``) when it is on a disk they
see, so a program compiles once per machine.
"""
from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Iterable, Iterator
from typing import Any

__all__ = ["RayUnavailable", "cpus_per_task_default", "ray_map", "ray_session"]

#: How long a wait for a task lasts before the stop request is looked at (seconds).
_POLL_SECONDS = 0.5
#: Off, Ray's services take the loopback address as the node's (as on macOS): a local
#: instance then listens on 127.0.0.1 only.
_LOOPBACK_ONLY = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
#: Ray sends usage statistics to its project's server unless this says no.
_USAGE_STATS = "RAY_USAGE_STATS_ENABLED"


class RayUnavailable(RuntimeError):
    """``--ray`` without Ray installed, or a cluster that cannot be reached."""


def cpus_per_task_default() -> int:
    """The CPUs a task asks for when not told: every core of this machine.

    >>> cpus_per_task_default() >= 1
    True
    """
    return max(1, os.cpu_count() or 1)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise RayUnavailable("--ray needs Ray: pip install 'jaxgrasp[ray]'") from None
    return ray


class ray_session:
    """``with ray_session(address) as ray:`` a Ray instance for the block: a local one
    (127.0.0.1, no dashboard) when ``address`` is None, stopped at the end; else the
    cluster at ``address``, left running.

    Args:
      address: None, ``auto``, or ``HOST:PORT`` of a cluster's head.
      env: environment variables the workers get (the compilation cache folder...).

    Raises:
      RayUnavailable: Ray is not installed, or the cluster cannot be joined.
    """

    def __init__(self, address: str | None = None, env: dict[str, str] | None = None):
        self.address, self.env = address, dict(env or {})
        self.ray = None
        self.started = False
        self._restore = None

    def __enter__(self):
        os.environ.setdefault(_USAGE_STATS, "0")
        if self.address is None:  # (read when Ray is imported) else Ray turns 127.0.0.1 into the machine's address
            os.environ.setdefault(_LOOPBACK_ONLY, "0")
        ray = _import_ray()
        constants = getattr(getattr(ray, "_private", None), "ray_constants", None)
        if self.address is None and getattr(constants, "ENABLE_RAY_CLUSTER", False):
            # Ray was imported before the variable was set: the same switch, in this process
            constants.ENABLE_RAY_CLUSTER = False
            self._restore = constants
        env = {_USAGE_STATS: "0", **self.env}
        kwargs: dict[str, Any] = {"runtime_env": {"env_vars": env}, "log_to_driver": False,
                                  "configure_logging": False}
        if ray.is_initialized():  # a caller's own session (the library used from a Ray program)
            self.ray = ray
            return ray
        try:
            with warnings.catch_warnings():
                # JAX warns at every fork; Ray forks only to exec its own processes
                warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
                self._init(ray, kwargs)
        except (ConnectionError, RuntimeError, ValueError) as err:
            where = "a local Ray instance" if self.address is None else f"the Ray cluster at {self.address}"
            raise RayUnavailable(f"cannot start {where}: {err}") from None
        self.ray, self.started = ray, True
        return ray

    def _init(self, ray, kwargs: dict) -> None:
        if self.address is None:
            ray.init(address="local", _node_ip_address="127.0.0.1", include_dashboard=False, num_cpus=os.cpu_count(),
                     **kwargs)
        else:
            ray.init(address=self.address, **kwargs)

    def __exit__(self, *exc):
        if self.started:
            self.ray.shutdown()
        if self._restore is not None:
            self._restore.ENABLE_RAY_CLUSTER = True
        return False


def ray_map(ray, fn: Callable, items: Iterable, *, common: Any = None, cpus_per_task: int | None = None,
            max_in_flight: int | None = None, poll: Callable[[], None] | None = None) -> Iterator[tuple[Any, Any]]:
    """``fn(item, common)`` for every item as Ray tasks; yields ``(item, result)`` as each
    finishes (not in order).

    Args:
      ray: the ``ray`` module of a :class:`ray_session`.
      fn: a picklable top-level function.
      items: small picklable arguments, one task each.
      common: one object every task gets (put into Ray's object store once).
      cpus_per_task: the CPUs a task asks for (:func:`cpus_per_task_default`).
      max_in_flight: tasks submitted at once (default: as many as the cluster's CPUs hold,
        at least one); the rest wait, so a stopped run loses at most these.
      poll: called about twice a second while waiting (a stop request raises there; the
        unfinished tasks are then cancelled).

    Yields:
      (item, result), the first finished first. A task's error is raised here.
    """
    cpus = cpus_per_task or cpus_per_task_default()
    total = int(ray.cluster_resources().get("CPU", cpus))
    cpus = min(cpus, max(total, 1))  # a task must fit some machine of the cluster
    limit = max_in_flight or max(1, total // cpus)
    remote = ray.remote(num_cpus=cpus)(fn)
    shared = ray.put(common)
    pending: dict = {}
    queue = iter(items)
    try:
        for item in queue:
            pending[remote.remote(item, shared)] = item
            if len(pending) >= limit:
                break
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=_POLL_SECONDS)
            if not ready:
                if poll is not None:
                    poll()
                continue
            item = pending.pop(ready[0])
            nxt = next(queue, None)
            if nxt is not None:
                pending[remote.remote(nxt, shared)] = nxt
            yield item, ray.get(ready[0])
    finally:
        for ref in pending:  # stopped early: the unfinished tasks are not wanted
            ray.cancel(ref)
