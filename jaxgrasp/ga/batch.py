"""Solving frames: ``solve_batch`` (a batch in one compiled GA program), ``solve`` (one frame)
and the finalize that turns the GA's best genomes into results.

A batch is two compiled programs: the GA of all frames in a work pool (pool.py), split over
devices (devices.py), then the finalize (the config's polish and every field of the
results, gathered for all frames at once from one table of contact rows).
"""
from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec as P

from ..boundary import Boundary
from ..checks import check_boundary, check_config, check_type
from ..closure import FORM_CLOSURE_TOL, accessibility_of_arcs, epsilon_of_contacts, margin_of_contacts
from ..contacts import TABLE_FREEDOM_START, TABLE_FREEDOM_WIDTH, RowTable, contact_table, contacts_of_rows, take_rows
from ..objective import penalized, terms_of_contacts
from ..problem import GraspProblem
from .arrays import sort4
from .config import GAConfig, GAParams, GAStructure
from .fitness import tolerance_of
from .devices import FRAME_AXIS, frame_devices, frame_mesh, frame_specs, pad_frames
from .operators import decode
from .local_search import POLISH_MOVES, polish
from .pool import POOL_SLOTS, initial_carry, solve_pool
from .rng import check_keys, frame_seeds


class SolveResult(NamedTuple):
    """One frame's answer (a batch carries a leading axis on every field)."""

    indices: jax.Array  # (4,) int32, sorted
    points: jax.Array  # (4, 2) mm
    normals: jax.Array  # (4, 2) inward unit normals
    objective: jax.Array  # the config's objective penalized: value + violations * -1e20
    value: jax.Array  # the config's objective, exact: eq. 2's value (mm) or epsilon (unit-free)
    violations: jax.Array  # int32, u1 + u2 + u3 + u4 + u5 (0 = feasible), u4 robust with a tolerance
    feasible: jax.Array  # bool, violations == 0: the grasp meets every constraint of the config
    epsilon: jax.Array  # Ferrari-Canny quality
    robust_margin: jax.Array  # epsilon - the largest wrench perturbation of the config's tolerance
    form_closure: jax.Array  # bool, exact test
    accessibility_closure: jax.Array  # bool, the paper's translational test
    generations: jax.Array  # int32
    stop_reason: jax.Array  # int32, STOP_*
    refined: jax.Array  # bool, the contacts moved by refine.refine_frames (False from the GA)
    history: jax.Array | None  # (H,) best fitness per generation, when asked


def finalize_frames(boundaries, states, params, structure: GAStructure, histories=None,
                    references=None) -> SolveResult:
    """The solve results of finished frames (every argument with a leading frame axis F;
    ``states`` a ``GAState`` or anything with its ``best_genome``, ``generation`` and
    ``stop_reason``), after the config's polish.

    The polish runs frame by frame (vmapped, or ``lax.map`` for the pair and triple
    polish, whose N^2 trials per frame run much slower vmapped over frames on the CPU and
    take memory per frame); the results are then gathered for all frames at once from
    one table of contact rows (``contact_table`` of all frames, (F x bucket, 9)), not
    vmapped: a vmapped gather compiles to several kernels per field.
    """
    n, bucket = boundaries.points.shape[:2]
    idx, bad = decode(states.best_genome, structure)  # the F best genomes, decoded at once
    idx = sort4(idx)  # (genomes are in [0, count): see evaluate)
    if structure.polish != "none":
        def polish_one(args):
            b, i, p, r = args
            return polish(b, i, p, moves=POLISH_MOVES[structure.polish], reference=r, structure=structure)[0]

        args = (boundaries, idx, params, references)
        idx = jax.lax.map(polish_one, args) if structure.polish in ("pairs", "triples") else jax.vmap(polish_one)(args)
        bad = jnp.zeros_like(bad)  # polish works on positions: exactly four fingers
    table = contact_table(boundaries).reshape(n * bucket, -1)
    cols = [idx[:, j] for j in range(4)]
    rows = [take_rows(RowTable(table, np.arange(n, dtype=np.int32) * bucket), c) for c in cols]  # (F, 9)
    con = contacts_of_rows(rows, cols, structure.robust)
    robust = tolerance_of(params) if structure.robust else None
    # the config's objective, as the GA ranked by it: objective and value hold its value
    terms = terms_of_contacts(con, boundaries.rho, params.min_separation_mm, FORM_CLOSURE_TOL, robust=robust,
                              objective=structure.objective)
    terms = terms._replace(violations=terms.violations + bad.astype(jnp.int32))
    epsilon = epsilon_of_contacts(con, boundaries.rho, FORM_CLOSURE_TOL)
    margin = margin_of_contacts(con, boundaries.rho, robust, epsilon)
    arcs = [jnp.stack([r[:, column] for r in rows], -1) for column in (TABLE_FREEDOM_START, TABLE_FREEDOM_WIDTH)]
    return SolveResult(
        indices=idx,
        points=con.points(),
        normals=con.normals(),
        objective=penalized(terms),
        value=terms.value,
        violations=terms.violations,
        feasible=terms.violations == 0,
        epsilon=epsilon,
        robust_margin=margin,
        form_closure=terms.form_closure,
        accessibility_closure=accessibility_of_arcs(*arcs),
        generations=states.generation,
        stop_reason=states.stop_reason,
        refined=jnp.zeros(n, bool),
        history=histories,
    )


#: XLA options of the GA's programs: LLVM at -O1 compiles faster than at -O2 and the
#: programs run as fast (docs/performance.md, "GA").
COMPILER_OPTIONS = {"xla_backend_optimization_level": 1}


# A batch is two compiled programs: the GA (one while loop over generations) and the
# finalize of its results. JAX dispatches a CPU program asynchronously, so on the first
# call the finalize program is traced and compiled while the GA runs, instead of before it.
# With a mesh (several devices), each program runs as one shard_map (devices.py).
@partial(jax.jit, static_argnames=("structure", "history_length", "slots", "mesh"),
         compiler_options=COMPILER_OPTIONS)
def _solve_pool_jit(boundaries, params, keys, init, carry0, structure: GAStructure, history_length: int,
                    slots: int, mesh=None):
    def pool(b, p, k, i, c):
        share = b.points.shape[0]
        if k.ndim > 0:
            seeds = frame_seeds(k, share)
        else:  # frame j of the batch folds the key with j (as without a mesh)
            first = 0 if mesh is None else jax.lax.axis_index(FRAME_AXIS) * share
            seeds = frame_seeds(k, share, first)
        return solve_pool(b, p, seeds, i, structure, history_length, slots, c)

    if mesh is None:
        return pool(boundaries, params, keys, init, carry0)
    specs = (frame_specs(boundaries), frame_specs(params), frame_specs(keys), frame_specs(init), P())
    # (check_vma off here and in finalize: loop carries start replicated and become
    # per-device state; the devices never communicate)
    return jax.shard_map(pool, mesh=mesh, in_specs=specs, out_specs=P(FRAME_AXIS), check_vma=False)(
        boundaries, params, keys, init, carry0)


def _finalize(boundaries, records, params, histories, structure: GAStructure, mesh=None):
    def finalize(b, r, p, h):
        share = b.points.shape[0]
        per_frame = jax.tree_util.tree_map(lambda v: jnp.broadcast_to(v, (share,)), p)  # (scalars or (share,))
        return finalize_frames(b, r, per_frame, structure, h)

    if mesh is None:
        return finalize(boundaries, records, params, histories)
    specs = (frame_specs(boundaries), P(FRAME_AXIS), frame_specs(params), P(FRAME_AXIS))
    return jax.shard_map(finalize, mesh=mesh, in_specs=specs, out_specs=P(FRAME_AXIS), check_vma=False)(
        boundaries, records, params, histories)


#: XLA options of the finalize without polish: a few hundred operations a frame, which LLVM
#: at -O0 compiles in about half the time and runs in a millisecond (docs/performance.md,
#: "GA"). With a polish, the finalize takes the GA's options (the polish is N^2 trials a frame).
LIGHT_COMPILER_OPTIONS = {"xla_backend_optimization_level": 0}
_finalize_jit = partial(jax.jit, static_argnames=("structure", "mesh"), compiler_options=COMPILER_OPTIONS)(_finalize)
_finalize_light_jit = partial(jax.jit, static_argnames=("structure", "mesh"),
                              compiler_options=LIGHT_COMPILER_OPTIONS)(_finalize)


def solve_batch(
    boundaries: Boundary,
    config: GAConfig | None = None,
    keys=None,
    init=None,
    *,
    params: GAParams | None = None,
    history: bool = False,
    slots: int = POOL_SLOTS,
    devices=None,
    problem: GraspProblem | None = None,
) -> SolveResult:
    """Solve a batch of frames with one compiled GA.

    Args:
      boundaries: a batched ``Boundary`` (leading axis F), e.g. from ``pad_boundaries``.
      config: a ``GAConfig`` (default ``GAConfig()``).
      keys: F jax.random keys, or one key (frame i then uses its seed words folded
        with i, ``frame_seeds``).
      init: optional (F, k, 4) indices that seed the first k genomes of each frame.
      params: optional ``GAParams`` overriding the config's rates and limits; each field a
        scalar or an (F,) array (a per-frame sweep in one program).
      history: also return the best fitness of each generation, (F, max_generations).
      slots: frames run at once (``POOL_SLOTS``), per device; a stopped frame's slot goes
        to the next frame. The answer does not depend on it, only the time (and its
        compile: a different value compiles anew).
      devices: the devices the frames are split over, one work pool each: None (all local
        devices; on a CPU that is one unless ``jax_num_cpu_devices`` was set when JAX
        started, see ``use_cpu_cores``), a count (the first that many), a device, or a
        sequence of distinct devices. Each takes a contiguous share of ceil(F / devices)
        frames (the last frame repeated, for one generation, to fill the last share). The
        answer does not depend on it.
      problem: the ``GraspProblem`` to solve (four frictionless fingers): it replaces the
        config's objective, tolerances and separation (``GAConfig.with_problem``). None:
        the config's own (``config.problem``). Not with ``params``, which holds them too.

    Returns:
      A ``SolveResult`` with a leading axis F on every field.
    """
    config = GAConfig() if config is None else config
    check_boundary("solve_batch", boundaries, (3,), name="boundaries", hint="for one frame use solve")
    check_config("solve_batch", "config", config, GAConfig)
    if problem is not None:
        if params is not None:  # (params carries a separation and tolerances of its own)
            raise ValueError("solve_batch: give problem= or params=, not both: params holds the separation and "
                             "tolerances; build it from config.with_problem(problem).params()")
        config = config.with_problem(problem, "solve_batch")
    if params is not None:
        check_type("solve_batch", "params", params, GAParams, hint="config.params() gives one to edit")
    n = boundaries.points.shape[0]
    if keys is None:
        raise ValueError("solve_batch needs keys: pass jax.random.key(seed) or one key per frame")
    keys = check_keys(keys, n)
    if init is not None:
        init = jnp.asarray(init, jnp.int32)
        if init.ndim != 3 or init.shape[0] != n or init.shape[2] != 4:
            raise ValueError(f"init must have shape ({n}, k, 4), got {init.shape}")
        if init.shape[1] > config.generation_size:
            raise ValueError("init holds more genomes than the generation size")
    params = config.params() if params is None else params
    length = config.max_generations if history else 0
    if not isinstance(slots, int) or isinstance(slots, bool) or slots < 1:
        raise ValueError(f"slots must be a positive integer, got {slots!r}")
    devices = frame_devices(devices, n)
    mesh = frame_mesh(devices)
    # every point graspable (the usual case): the generations skip gathering the mask
    structure = config.structure()._replace(masked=not boundaries.all_graspable())
    total = n
    if mesh is None:  # on the one device asked for (arrays on others would take the program there)
        boundaries, params, keys, init = jax.device_put((boundaries, params, keys, init), devices[0])
    else:  # every device takes ceil(n / devices) frames (the last one repeated)
        total = mesh.devices.size * -(-n // mesh.devices.size)
        boundaries = jax.tree_util.tree_map(lambda x: pad_frames(x, total), boundaries)
        params = GAParams(*(pad_frames(v, total) if np.ndim(v) > 0 else v for v in params))
        if total > n:  # the repeated frames stop after one generation (their results are dropped)
            limit = np.broadcast_to(np.asarray(params.max_generations, np.int32), (total,)).copy()
            limit[n:] = 1
            params = params._replace(max_generations=limit)
        if init is not None:
            init = pad_frames(init, total)
        if keys.ndim > 0 and total > n:  # (typed keys have no host form: a small device op)
            keys = jnp.concatenate([keys, jnp.repeat(keys[-1:], total - n)])
    share = total if mesh is None else total // mesh.devices.size  # frames per work pool
    slots = min(slots, share)
    carry0 = initial_carry(share, slots, structure, boundaries.points.shape[1], length)
    records, histories = _solve_pool_jit(boundaries, params, keys, init, carry0, structure, length, slots, mesh)
    finalize = _finalize_light_jit if structure.polish == "none" else _finalize_jit
    out = finalize(boundaries, records, params, histories, structure, mesh)
    return out if total == n else jax.tree_util.tree_map(lambda x: x[:n], out)


def solve(boundary: Boundary, config: GAConfig | None = None, key=None, init=None, **kwargs) -> SolveResult:
    """Solve one frame: ``solve_batch`` on a batch of one (its keyword arguments, ``problem=``
    among them), unbatched result.

    >>> import jax, jaxgrasp as jg
    >>> pts = [[x, 0] for x in range(40)] + [[40, y] for y in range(30)] + \\
    ...       [[40 - x, 30] for x in range(40)] + [[0, 30 - y] for y in range(30)]
    >>> r = jg.solve(jg.Boundary.from_points(pts), jg.GAConfig(stall_generations=200), jax.random.key(0))
    >>> bool(r.form_closure), int(r.violations)
    (True, 0)
    """
    check_boundary("solve", boundary, (2,), hint="use solve_batch, or .select(i) for one frame")
    if config is not None:
        check_config("solve", "config", config, GAConfig)
    if key is None:
        raise ValueError("solve needs a key: pass jax.random.key(seed)")
    check_keys(key, 1, "solve")
    batch = jax.tree_util.tree_map(lambda x: x[None], boundary)
    init = None if init is None else jnp.asarray(init)[None]
    out = solve_batch(batch, config, jnp.asarray(key)[None] if jnp.ndim(key) == 0 else key, init, **kwargs)
    return jax.tree_util.tree_map(lambda x: x[0], out)
