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
  the others; see the README). The head is tried first with a plain TCP connection and
  Ray's own connection runs under :data:`CONNECT_SECONDS`: nothing there, another Ray
  version, a cluster that wants a token, or no answer is a :class:`RayUnavailable` naming
  the address and the reason. A loopback address (``127.0.0.1:PORT``) makes this process
  a node of 127.0.0.1 too (Ray would otherwise swap it for the machine's address).

Every task asks for ``cpus_per_task`` CPUs (:func:`task_cpus`: by default this machine's
cores, but never more than the cluster's largest node has); as many tasks run at once as
the nodes hold. JAX runs one compiled call over all the cores it is given; a task that asks
for fewer cores than its machine has runs on cores no other task holds
(``jaxgrasp.core_claims``: unpinned, XLA's threads of every worker share every core). Each
task gives back the compiled programs it wrote and the tasks submitted after it get them
(``jaxgrasp.ray_compiled``: through Ray's object store, so the nodes need no shared disk;
workers use the driver's compilation cache folder ``JAXGRASP_COMPILE_CACHE`` when they
can, else their node's). A task lost with its node is run again
elsewhere by Ray (:data:`TASK_RETRIES` times); a lost head ends the run with
:class:`RayUnavailable` after the caller has written what finished.
"""
from __future__ import annotations

import ipaddress
import logging
import os
import socket
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from .core_claims import claim_cores
from .ray_compiled import CompiledExchange, run_sharing

__all__ = ["CONNECT_SECONDS", "TASK_RETRIES", "RayUnavailable", "cpus_per_task_default", "node_cpus",
           "parse_address", "ray_map", "ray_session", "run_task", "task_cpus"]

#: How long joining a cluster may take before the run gives up (seconds).
CONNECT_SECONDS = 10.0
#: How often Ray runs a task again whose node was lost.
TASK_RETRIES = 5
#: How long a wait for a task lasts before the stop request and the head are looked at (seconds).
_POLL_SECONDS = 0.25
#: Off, Ray's services take the loopback address as the node's (as on macOS): a local
#: instance then listens on 127.0.0.1 only, and a loopback head is joined as 127.0.0.1.
_LOOPBACK_ONLY = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
#: Ray sends usage statistics to its project's server unless this says no.
_USAGE_STATS = "RAY_USAGE_STATS_ENABLED"


class RayUnavailable(RuntimeError):
    """``--ray`` without Ray installed, a cluster that cannot be joined or was lost, or a
    task no node can run."""


def cpus_per_task_default() -> int:
    """The CPUs a task asks for when not told, before the cluster is seen: every core of
    this machine (:func:`task_cpus` caps it at the largest node).

    >>> cpus_per_task_default() >= 1
    True
    """
    return max(1, os.cpu_count() or 1)


def parse_address(address: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:PORT`` for IPv6) as (host, port).

    >>> parse_address("127.0.0.1:6379")
    ('127.0.0.1', 6379)

    Raises:
      RayUnavailable: not of that form.
    """
    host, sep, port = address.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise RayUnavailable(f"--ray {address}: not the address of a Ray head: give HOST:PORT "
                             "(as `ray start --head --port PORT` prints it) or auto")
    return host, int(port)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _probe(address: str, timeout: float = 5.0) -> None:
    """A TCP connection to the head's port: RayUnavailable when nothing listens there."""
    host, port = parse_address(address)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return
    except socket.gaierror as err:
        reason = f"the host {host!r} is not known ({err.strerror})"
    except ConnectionRefusedError:
        reason = "nothing listens there (no Ray head at that port: `ray start --head` prints the address)"
    except (TimeoutError, socket.timeout):
        reason = f"no answer within {timeout:g} s (a firewall, or a machine that is down)"
    except OSError as err:
        reason = err.strerror or str(err)
    raise RayUnavailable(f"cannot join the Ray cluster at {address}: {reason}")


def _reason(err: BaseException) -> str:
    """Ray's error on joining, in a line: the version mismatch or the token named."""
    text = str(err)
    first = text.strip().splitlines()[0] if text.strip() else type(err).__name__
    if "Version mismatch" in text:
        lines = [ln.strip() for ln in text.splitlines() if ln.strip().startswith(("Ray:", "Python:"))]
        return "version mismatch (cluster, then this process: " + ", ".join(lines) + "); install the same Ray and Python"
    if type(err).__name__ == "AuthenticationError" or "token" in text.lower() or "authenticat" in text.lower():
        return (f"authentication: {first} (a cluster started with token authentication wants its token here: "
                "RAY_AUTH_MODE=token and the token in ~/.ray/auth_token or RAY_AUTH_TOKEN)")
    return first


class _NotMainThreadNote(logging.Filter):
    """Drops Ray's note that it set no SIGTERM handler (on purpose: the run has its own)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "SIGTERM handler is not set" not in record.getMessage()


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
      connect_seconds: how long joining may take (:data:`CONNECT_SECONDS`).

    Attributes:
      head: the head's ``HOST:PORT`` once joined (None for a local instance).

    Raises:
      RayUnavailable: Ray is not installed, or the cluster cannot be joined (the address
        and the reason named).
    """

    def __init__(self, address: str | None = None, env: dict[str, str] | None = None,
                 connect_seconds: float = CONNECT_SECONDS):
        self.address, self.env, self.connect_seconds = address, dict(env or {}), connect_seconds
        self.ray = None
        self.head = None
        self.started = False
        self._restore = None

    def __enter__(self):
        os.environ.setdefault(_USAGE_STATS, "0")
        joining = self.address is not None and self.address != "auto"
        if joining:
            _probe(self.address)
        loopback = self.address is None or (joining and _is_loopback(parse_address(self.address)[0]))
        if loopback:  # (read when Ray is imported) else Ray turns 127.0.0.1 into the machine's address
            os.environ.setdefault(_LOOPBACK_ONLY, "0")
        ray = _import_ray()
        constants = getattr(getattr(ray, "_private", None), "ray_constants", None)
        if loopback and getattr(constants, "ENABLE_RAY_CLUSTER", False):
            # Ray was imported before the variable was set: the same switch, in this process
            constants.ENABLE_RAY_CLUSTER = False
            self._restore = constants
        env = {_USAGE_STATS: "0", **self.env}
        kwargs: dict[str, Any] = {"runtime_env": {"env_vars": env}, "log_to_driver": False,
                                  "configure_logging": False}
        if ray.is_initialized():  # a caller's own session (the library used from a Ray program)
            self.ray = ray
            return ray
        where = "a local Ray instance" if self.address is None else f"the Ray cluster at {self.address}"
        try:
            self._init_within(ray, kwargs, where)
        except RayUnavailable:
            self._undo()
            raise
        self.ray, self.started = ray, True
        if self.address is not None:
            self.head = ray.get_runtime_context().gcs_address
        return ray

    def _init_within(self, ray, kwargs: dict, where: str) -> None:
        """``ray.init`` of a cluster in a helper thread, given :attr:`connect_seconds` (Ray's
        own retries last minutes); a local instance's in this thread (started from another
        thread, its services die within a minute)."""
        if self.address is None:
            try:
                with warnings.catch_warnings():
                    # JAX warns at every fork; Ray forks only to exec its own processes
                    warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
                    self._init(ray, kwargs)
            except (ConnectionError, RuntimeError, ValueError) as err:
                raise RayUnavailable(f"cannot start {where}: {_reason(err)}") from None
            return
        outcome: dict = {}

        def init():
            try:
                with warnings.catch_warnings():
                    # JAX warns at every fork; Ray forks only to exec its own processes
                    warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
                    self._init(ray, kwargs)
                outcome["ok"] = True
            except BaseException as err:  # handed to the caller's thread
                outcome["error"] = err

        thread = threading.Thread(target=init, name="ray-init", daemon=True)
        quiet = _NotMainThreadNote()
        logging.getLogger("ray._private.worker").addFilter(quiet)
        try:
            # (a thread also keeps Ray's own SIGTERM handler, sys.exit, off the run's)
            deadline = time.monotonic() + self.connect_seconds
            thread.start()
            while thread.is_alive() and time.monotonic() < deadline:
                thread.join(0.1)  # short joins: a signal's handler runs meanwhile
        finally:
            logging.getLogger("ray._private.worker").removeFilter(quiet)
        if thread.is_alive():
            raise RayUnavailable(f"cannot join {where}: no answer from Ray within {self.connect_seconds:g} s "
                                 "(is it the port of a Ray head's GCS? `ray status --address ADDRESS` checks)")
        err = outcome.get("error")
        if err is not None:
            if isinstance(err, (KeyboardInterrupt, SystemExit)):
                raise err
            raise RayUnavailable(f"cannot {'start' if self.address is None else 'join'} {where}: {_reason(err)}") from None

    def _init(self, ray, kwargs: dict) -> None:
        if self.address is None:
            ray.init(address="local", _node_ip_address="127.0.0.1", include_dashboard=False, num_cpus=os.cpu_count(),
                     **kwargs)
        else:
            ray.init(address=self.address, **kwargs)

    def _undo(self) -> None:
        if self._restore is not None:
            self._restore.ENABLE_RAY_CLUSTER = True
            self._restore = None

    def __exit__(self, *exc):
        if self.started:
            self.ray.shutdown()
        self._undo()
        return False


def node_cpus(ray) -> list[int]:
    """The CPUs of every alive node of the cluster (a node of fractional CPUs rounded down)."""
    return [int(n.get("Resources", {}).get("CPU", 0)) for n in ray.nodes() if n.get("Alive")]


def task_cpus(ray, asked: int | None = None) -> int:
    """The CPUs a task asks for: ``asked``, or this machine's cores capped at the largest
    node's (a task bigger than every node would wait for ever).

    Raises:
      RayUnavailable: no node has ``asked`` CPUs (or the cluster has no CPU at all).
    """
    nodes = node_cpus(ray)
    largest = max(nodes, default=0)
    if largest < 1:
        raise RayUnavailable("the Ray cluster has no node with a CPU: no task can run")
    if asked is None:
        return min(cpus_per_task_default(), largest)
    if asked > largest:
        raise RayUnavailable(f"--ray-cpus {asked}: no node of the Ray cluster has {asked} CPUs (its {len(nodes)} "
                             f"node{'s' * (len(nodes) != 1)} have {', '.join(map(str, sorted(nodes)))}): "
                             f"give --ray-cpus {largest} or less")
    return asked


def task_slots(ray, cpus: int) -> int:
    """How many tasks of ``cpus`` CPUs the alive nodes run at once (at least one)."""
    return max(1, sum(n // cpus for n in node_cpus(ray)))


def _head_lost(head: str | None) -> bool:
    if head is None:
        return False
    try:
        _probe(head, timeout=2.0)
    except RayUnavailable:
        return True
    return False


def run_task(fn: Callable, item, common, offered, cpus: int):
    """A Ray task as :func:`ray_map` runs it: on ``cpus`` cores of its machine that no other
    worker holds (``core_claims``), with the run's compiled programs (``ray_compiled``)."""
    claim_cores(cpus)
    return run_sharing(fn, item, common, offered)


def ray_map(ray, fn: Callable, items: Iterable, *, common: Any = None, cpus_per_task: int | None = None,
            max_in_flight: int | None = None, poll: Callable[[], None] | None = None,
            head: str | None = None, exchange: CompiledExchange | None = None) -> Iterator[tuple[Any, Any]]:
    """``fn(item, common)`` for every item as Ray tasks; yields ``(item, result)`` as each
    finishes (not in order).

    Args:
      ray: the ``ray`` module of a :class:`ray_session`.
      fn: a picklable top-level function.
      items: small picklable arguments, one task each.
      common: one object every task gets (put into Ray's object store once).
      cpus_per_task: the CPUs a task asks for (:func:`task_cpus` checks it against the nodes).
      max_in_flight: tasks submitted at once (default: twice what the nodes run at once, so
        a node never waits for the driver); the rest wait, so a stopped run loses at most these.
      poll: called about four times a second while waiting (a stop request raises there;
        the unfinished tasks are then cancelled).
      head: the cluster head's ``HOST:PORT`` (``ray_session.head``): while waiting, a head
        that stopped answering raises RayUnavailable.
      exchange: the compiled programs passed between the tasks (``ray_compiled``; default
        one for this call: give one to keep them over several calls and read its ``stats``).

    Yields:
      (item, result), the first finished first. A task's error is raised here.

    Raises:
      RayUnavailable: no node can run a task of ``cpus_per_task`` CPUs, or the head was lost.
    """
    cpus = task_cpus(ray, cpus_per_task)
    limit = max_in_flight or 2 * task_slots(ray, cpus)
    remote = ray.remote(num_cpus=cpus, max_retries=TASK_RETRIES)(run_task)
    exchange = CompiledExchange() if exchange is None else exchange
    shared = ray.put(common)
    pending: dict = {}
    queue = iter(items)
    waits = 0
    submit = lambda it: remote.remote(fn, it, shared, exchange.offer(ray), cpus)  # noqa: E731
    try:
        for item in queue:
            pending[submit(item)] = item
            if len(pending) >= limit:
                break
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=_POLL_SECONDS)
            if not ready:
                if poll is not None:
                    poll()
                waits += 1
                if waits % 8 == 0 and _head_lost(head):  # every 2 s: Ray's own wait would last minutes
                    raise RayUnavailable(f"lost the Ray cluster's head at {head}: the run stops with what finished "
                                         "(start the head again, then --resume)")
                continue
            item = pending.pop(ready[0])
            result, package = ray.get(ready[0])
            exchange.absorb(package)  # before the next submission: it gets these programs too
            nxt = next(queue, None)
            if nxt is not None:
                pending[submit(nxt)] = nxt
            yield item, result
    finally:
        for ref in pending:  # stopped early: the unfinished tasks are not wanted
            try:
                ray.cancel(ref)
            except Exception:  # a lost cluster cannot cancel: nothing to stop there
                pass
