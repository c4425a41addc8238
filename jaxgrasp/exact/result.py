"""What a proof hands back: ``ExhaustiveResult`` (host values), built from the program's
outputs, which cross to the host packed into two vectors (one transfer each)."""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["PACKED_FLOATS", "PACKED_INTS", "ExhaustiveResult", "pack_outputs", "result_fields", "unpack_outputs"]


class ExhaustiveResult(NamedTuple):
    """The global optimum of one boundary, and counts over all quadruples (host values).

    Fields:
      indices: (4,) int32, the optimal quadruple, sorted (i < j < k < l).
      objective: the maximized objective of it, penalized (value + violations * -1e20).
      value: the maximized objective itself: eq. 2's (|M_cw| + |M_ccw|) / (N_cw - N_ccw + 0.01)
        (mm), or epsilon with ``objective="epsilon"`` (unit-free).
      violations: u1 + u2 + u3 + u4 + u5 (0 = feasible).
      feasible: violations == 0: the optimum meets every constraint (separation, robust
        closure with a tolerance, ...); False when no quadruple does.
      form_closure: the exact test.
      epsilon: its Ferrari-Canny quality.
      robust_margin: epsilon - the largest wrench perturbation of the tolerance (> 0: it
        stays in form closure under it; epsilon itself without a tolerance).
      n_quadruples: C(N, 4).
      n_feasible: the number of feasible quadruples.
      n_within_1pct: feasible quadruples whose maximized quantity (the value, or epsilon for
        ``objective="epsilon"``) is >= opt - 0.01 |opt| (float32), the optimum included; 0
        when nothing is feasible.
      seconds: wall time of the call (compilation included on a first call).
      top_indices: (top_k, 4) the best ``top_k`` quadruples, best first (row 0 is
        ``indices``); rows of -1 where fewer quadruples exist.
      top_fitness: (top_k,) their fitness (``objective.fitness``): the value (or epsilon)
        when feasible, else -1e20 * violations; -inf for missing rows.
      n_boxes: the boxes of tiles I <= J <= K <= L the quadruples are enumerated in.
      boxes_opened: the boxes the search visited, in decreasing order of their bound (all
        of them with ``count=True``).
      boxes_pruned: n_boxes - boxes_opened: boxes never looked at, each with a bound <=
        ``closing_bound``.
      boxes_scanned: the boxes whose quadruples were evaluated one by one.
      closing_bound: the certificate: the largest bound of a pruned box (-inf when none
        was pruned). It is below ``top_fitness[-1]`` (and below max(top_fitness[-1],
        incumbent floor) at the stop), so no pruned box holds a quadruple that could enter
        the top list.
      incumbent_fitness: the best key (value, or epsilon) of a feasible incumbent row;
        -inf without one.
      restarted: the incumbent's floor was not confirmed by the search and it ran again
        without it (never expected; the answer is exact either way).

    With ``count=False`` the counts ``n_feasible`` and ``n_within_1pct`` are -1 (not
    computed). A batch (``exhaustive_batch``) holds the same fields with a leading frame
    axis (``frame(i)`` gives frame i's).
    """

    indices: np.ndarray
    objective: float
    value: float
    violations: int
    feasible: bool
    form_closure: bool
    epsilon: float
    robust_margin: float
    n_quadruples: int
    n_feasible: int
    n_within_1pct: int
    seconds: float
    top_indices: np.ndarray
    top_fitness: np.ndarray
    n_boxes: int
    boxes_opened: int
    boxes_pruned: int
    boxes_scanned: int
    closing_bound: float
    incumbent_fitness: float
    restarted: bool

    def frame(self, i: int) -> ExhaustiveResult:
        """Frame i of a batched result (``exhaustive_batch``) as one frame's result."""
        scalar = {"indices", "top_indices", "top_fitness"}
        out = {}
        for name, v in self._asdict().items():
            if name == "seconds":
                out[name] = float(v)
            elif name in scalar:
                out[name] = np.asarray(v[i])
            else:
                out[name] = np.asarray(v[i]).item()
        return ExhaustiveResult(**out)


def result_fields(out: dict, n_quadruples, seconds: float, count: bool) -> dict:
    """The fields of an ``ExhaustiveResult`` from a program's host values (a frame, or a
    batch with a leading axis on every value): counts as int64 (-1 without ``count``)."""
    u64s = lambda words: (np.asarray(words[1], np.uint64) << np.uint64(32)) | np.asarray(words[0], np.uint64)
    n_feasible = u64s(out["n_feasible"]).astype(np.int64) if count else np.full(np.shape(out["value"]), -1, np.int64)
    if count:
        n_within = np.where(n_feasible > 0, u64s(out["n_within"]).astype(np.int64), 0)
    else:
        n_within = np.full(np.shape(out["value"]), -1, np.int64)
    violations = np.asarray(out["violations"], np.int32)
    n_boxes = np.asarray(out["n_boxes"], np.int64)
    opened = np.asarray(out["n_opened_boxes"], np.int64)
    return dict(
        indices=np.asarray(out["indices"], np.int32),
        # a feasible optimum's objective is its value, to the bit (the program computes the two apart)
        objective=np.where(violations == 0, np.asarray(out["value"], np.float32),
                           np.asarray(out["objective"], np.float32)).astype(np.float32),
        value=np.asarray(out["value"], np.float32),
        violations=violations,
        feasible=violations == 0,
        form_closure=np.asarray(out["form_closure"], bool),
        epsilon=np.asarray(out["epsilon"], np.float32),
        robust_margin=np.asarray(out["robust_margin"], np.float32),
        n_quadruples=np.asarray(n_quadruples, np.int64),
        n_feasible=n_feasible,
        n_within_1pct=n_within,
        seconds=seconds,
        top_indices=np.asarray(out["top_indices"], np.int32),
        top_fitness=np.asarray(out["top_fitness"], np.float32),
        n_boxes=n_boxes,
        boxes_opened=opened,
        boxes_pruned=n_boxes - opened,
        boxes_scanned=np.asarray(out["n_dense_boxes"], np.int64) + np.asarray(out["n_exact_boxes"], np.int64),
        closing_bound=np.asarray(out["closing_bound"], np.float32),
        incumbent_fitness=np.asarray(out["incumbent_best"], np.float32),
        restarted=np.asarray(out["restarts"]) > 0,
    )


#: The fields of ``prove``'s dict, packed into one int32 and one float32 vector for the
#: host (one transfer each instead of one per field: a warm proof takes a few ms).
PACKED_INTS = ("indices", "violations", "form_closure", "n_feasible", "n_within", "n_boxes", "n_triples",
               "n_exact_boxes", "n_dense_boxes", "n_pass2_boxes", "n_opened_boxes", "restarts", "top_indices")
PACKED_FLOATS = ("objective", "value", "epsilon", "robust_margin", "closing_bound", "floor", "incumbent_best",
                 "top_fitness")


def pack_outputs(out: dict):
    """(ints, floats): ``prove``'s dict as two vectors (uint32 words bitcast to int32)."""
    def ints(v):
        v = jnp.asarray(v)
        v = jax.lax.bitcast_convert_type(v, jnp.int32) if v.dtype == jnp.uint32 else v.astype(jnp.int32)
        return v.reshape(-1)

    flat_i = [ints(w) for name in PACKED_INTS for w in (out[name] if isinstance(out[name], tuple) else (out[name],))]
    flat_f = [jnp.asarray(out[name], jnp.float32).reshape(-1) for name in PACKED_FLOATS]
    return jnp.concatenate(flat_i), jnp.concatenate(flat_f)


def unpack_outputs(ints: np.ndarray, floats: np.ndarray, top_k: int) -> dict:
    """``pack_outputs`` undone on the host (numpy values)."""
    sizes = {"indices": 4, "top_indices": 4 * top_k, "n_feasible": 2, "n_within": 2, "top_fitness": top_k}
    out, at = {}, 0
    for name in PACKED_INTS:
        n = sizes.get(name, 1)
        v = ints[at:at + n]
        at += n
        if name in ("n_feasible", "n_within"):
            out[name] = tuple(v.view(np.uint32))
        elif name == "top_indices":
            out[name] = v.reshape(top_k, 4)
        else:
            out[name] = v if n > 1 else v[0]
    at = 0
    for name in PACKED_FLOATS:
        n = sizes.get(name, 1)
        out[name] = floats[at:at + n] if n > 1 or name == "top_fitness" else floats[at]
        at += n
    out["form_closure"] = bool(out["form_closure"])
    return out
