"""Warm-started and batched proofs (jaxgrasp.exact): ``exhaustive(..., incumbent=, count=)``
and ``exhaustive_batch``.

The reference is the cold ``exhaustive`` (count=True; itself checked against brute force in
test_exhaustive.py): a warm proof, a proof without counts and a batched proof must give
its optimum bit for bit (indices, objective, value, violations, epsilon, margin, the top
list), whatever the incumbent.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxgrasp.boundary import Boundary, pad_boundaries
from jaxgrasp.closure import tolerance
from jaxgrasp.exact import (
    ExhaustiveResult,
    exhaustive,
    exhaustive_batch,
    prove,
    search,
    warm_incumbents,
)
from jaxgrasp.exact.host import check_incumbent
from jaxgrasp.shapes import synthetic_suite

#: The fields that make the answer (everything but the counts and the search's own record).
ANSWER = ("indices", "objective", "value", "violations", "feasible", "form_closure", "epsilon", "robust_margin",
          "n_quadruples", "top_indices", "top_fitness")


def same_answer(warm: ExhaustiveResult, cold: ExhaustiveResult, counts: bool = False):
    """Bit for bit: numpy equality of every answer field (float32 values compared exactly)."""
    for name in ANSWER + (("n_feasible", "n_within_1pct") if counts else ()):
        a, b = np.asarray(getattr(warm, name)), np.asarray(getattr(cold, name))
        assert a.dtype == b.dtype and a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)


def certified(r: ExhaustiveResult):
    """The certificate holds: every pruned box's bound is below the list's last key."""
    assert r.boxes_opened + r.boxes_pruned == r.n_boxes
    if r.boxes_pruned:
        assert r.closing_bound < r.top_fitness[-1]
    else:
        assert r.closing_bound == -np.inf


#: The incumbent rows of the synthetic suite's proofs: ``warm_incumbents`` gives 17 (the grasp
#: and its 16 neighbours, WARM_REACH 2), padded by ``exhaustive`` to 24 rows of -1 (ignored). Cold
#: proofs and shorter incumbent lists there get the same 24 rows, so that they run the same programs.
ROWS = 24


def rows_of(incumbent=None, rows: int = ROWS) -> np.ndarray:
    """The incumbent padded with rows of -1 (ignored, as ``exhaustive`` pads it) to ``rows``
    rows; None: a cold proof (all rows -1)."""
    inc = np.full((0, 4), -1, np.int32) if incumbent is None else np.asarray(incumbent, np.int32).reshape(-1, 4)
    return np.concatenate([inc, np.full((rows - len(inc), 4), -1, np.int32)])


def rectangle(w=40, h=24, step=4):
    """A rectangle with evenly spaced points: symmetric, so optima tie exactly."""
    pts = [[x, 0] for x in range(0, w, step)] + [[w, y] for y in range(0, h, step)] + \
          [[w - x, h] for x in range(0, w, step)] + [[0, h - y] for y in range(0, h, step)]
    return Boundary.from_points(pts, window=1)


@pytest.fixture(scope="module")
def sequences():
    """8 of the synthetic suite's sequences, 2 frames each (4 mm spacing: 40-90 points), one
    bucket: 16 shapes (experiments/certified.py checks every frame of the whole suite)."""
    suite = synthetic_suite(0, n_sequences=8, frames=2, spacing_mm=4.0)
    return [[Boundary.from_points(p).repad(128) for p in seq] for seq in suite.sequences]


# ---------------------------------------------------------------- ties and bad incumbents
@pytest.mark.slow  # over 5 s of CPU in the dev loop (-m 'not slow'), most of it compiling
def test_tie_quick():
    """The rectangle's two tied optima (test_exhaustive's doctest: [1, 15, 17, 31] is kept,
    value 4800): the larger one as the incumbent still gives the smaller."""
    r = exhaustive(rectangle(), incumbent=[27, 25, 11, 9], count=False)
    assert r.indices.tolist() == [1, 15, 17, 31] and r.value == 4800.0 and r.incumbent_fitness == 4800.0
    assert r.n_feasible == -1 and not r.restarted
    certified(r)


@pytest.mark.slow
def test_tie_with_the_larger_quadruple_as_incumbent():
    """The incumbent is the larger of two exactly tied optima: its floor equals the box
    bound of neither, but the box holding the smaller one has bound >= the floor and is
    scanned, so the smaller wins, as in the cold search."""
    b = rectangle()
    cold = exhaustive(b, top_k=2)
    assert cold.top_fitness[0] == cold.top_fitness[1]  # mirror images tie exactly
    smaller, larger = cold.top_indices.tolist()
    assert smaller == [1, 15, 17, 31] and larger > smaller
    one = exhaustive(b)
    for inc in (larger, larger[::-1], [larger, larger], [larger, smaller]):
        for count in (False, True):
            r = exhaustive(b, incumbent=inc, count=count)
            same_answer(r, one, counts=count)
            certified(r)
            assert r.incumbent_fitness == cold.top_fitness[0]


@pytest.mark.slow
def test_bad_incumbents_change_nothing():
    b = rectangle()
    cold = exhaustive(b, top_k=2)  # top_k=2 as in the tie test above, to reuse its program
    rng = np.random.default_rng(0)
    bad = [
        np.array([0, 0, 0, 0]),  # repeated index
        np.array([[5, 2, 9, 1], [5, 2, 9, 1], [1, 2, 9, 5]]),  # repeats, unsorted
        np.array([[-1, 2, 3, 4], [0, 1, 2, 99]]),  # outside [0, count): ignored
        # random, mostly infeasible: 50 rows tried 8 at a time (the 8-row program of the others)
        *np.array_split(rng.integers(0, 32, (50, 4)), 7),
        np.array([cold.top_indices[1], cold.top_indices[0], cold.top_indices[1]]),  # the top list itself
    ]
    for inc in bad:
        for count in (False, True):
            r = exhaustive(b, top_k=2, incumbent=inc, count=count)
            same_answer(r, cold, counts=count)
            certified(r)
            assert not r.restarted


@pytest.mark.slow  # over 5 s (the quick loop's rule)
def test_counts_are_minus_one_without_count():
    b = rectangle()
    r = exhaustive(b, count=False)
    assert (r.n_feasible, r.n_within_1pct) == (-1, -1)
    assert r.indices.tolist() == [1, 15, 17, 31]


def test_rejects_bad_incumbents():
    b = rectangle()
    with pytest.raises(ValueError, match="integer"):
        exhaustive(b, incumbent=np.array([1.0, 2.0, 3.0, 4.0]))
    with pytest.raises(ValueError, match="shape"):
        exhaustive(b, incumbent=np.zeros((2, 3), np.int32))
    with pytest.raises(ValueError, match="unbatched|batched"):
        exhaustive_batch(b)
    with pytest.raises(ValueError, match="shape"):
        exhaustive_batch(pad_boundaries([b, b]), incumbents=np.zeros((3, 4), np.int32))
    with pytest.raises(ValueError, match="reach"):
        warm_incumbents(b, jnp.arange(4), b, reach=-1)


@pytest.mark.slow
def test_restart_when_the_floor_is_not_confirmed():
    """A floor above the true optimum (a negative slack, which the exact evaluation never
    gives) is not confirmed by the search: it runs again without it, same answer."""
    b = rectangle()
    cold = exhaustive(b)
    program = jax.jit(prove, static_argnames=("tile", "objective", "top_k", "exact_only", "robust", "count"))
    old = search.INCUMBENT_SLACK
    try:
        search.INCUMBENT_SLACK = -0.5  # floor = 1.5 q
        out = program(b, jnp.float32(0.0), tile=16, objective="paper", top_k=1, robust=False,
                      tolerance=tolerance(0.0, 0.0), incumbent=jnp.asarray([[1, 15, 17, 31]]), count=False)
    finally:
        search.INCUMBENT_SLACK = old
    assert int(out["restarts"]) == 1 and float(out["floor"]) == -np.inf
    assert np.asarray(out["indices"]).tolist() == cold.indices.tolist()
    assert np.float32(out["value"]) == np.float32(cold.value)


def test_warm_incumbents_map_and_neighbours():
    a = Boundary.from_points([[0, 0], [10, 0], [10, 10], [0, 10]], window=1)
    b = Boundary.from_points([[0, 0], [5, 0], [10, 0], [10, 10], [0, 10]], window=1)
    inc = np.asarray(warm_incumbents(a, jnp.array([0, 1, 2, 3]), b, reach=1))
    assert inc.shape == (9, 4)
    assert inc[0].tolist() == [0, 2, 3, 4]  # regrasp.map_contacts
    assert inc[1].tolist() == [4, 2, 3, 4] and inc[2].tolist() == [1, 2, 3, 4]  # finger 0 by -1, +1 (mod 5)
    batch = warm_incumbents(pad_boundaries([a, a]), jnp.array([[0, 1, 2, 3]] * 2), pad_boundaries([b, b]), reach=1)
    assert np.asarray(batch).shape == (2, 9, 4)


# ---------------------------------------------------------------- the synthetic suite
def run_sequences(sequences, **kw):
    """Per sequence: the cold proof of every frame (count=True), and for frames >= 1 the
    warm proofs (incumbent: the previous frame's optimum mapped onto the frame), with and
    without counts, checked bit for bit. Returns the number of frames checked.

    The cold proofs get as many rows of -1 (ignored: cold, as ``incumbent=None``) as the
    warm ones get candidates, so that both run one compiled program."""
    n = 0
    blank = np.full(np.shape(warm_incumbents(sequences[0][0], jnp.arange(4), sequences[0][0])), -1)
    assert check_incumbent(blank).shape[0] == ROWS  # (warm_incumbents' rows run the programs of ROWS rows)
    for seq in sequences:
        prev = None
        for b in seq:
            cold = exhaustive(b, incumbent=blank, **kw)
            if prev is not None:
                inc = warm_incumbents(prev[0], jnp.asarray(prev[1].indices), b)
                warm = exhaustive(b, incumbent=inc, count=False, **kw)
                same_answer(warm, cold)
                certified(warm)
                assert warm.incumbent_fitness <= cold.top_fitness[0] or not cold.feasible
                counted = exhaustive(b, incumbent=inc, **kw)
                same_answer(counted, cold, counts=True)
                n += 1
            nocount = exhaustive(b, incumbent=blank, count=False, **kw)
            same_answer(nocount, cold)
            certified(nocount)
            prev = (b, cold)
    return n


@pytest.mark.slow
@pytest.mark.parametrize("kw", [
    {},
    {"min_separation_mm": 8.0},
    {"normal_tolerance_deg": 3.0, "slide_tolerance_mm": 0.5},
    {"objective": "epsilon", "min_separation_mm": 4.0, "normal_tolerance_deg": 3.0, "slide_tolerance_mm": 0.5},
], ids=["paper", "separation", "robust", "epsilon-robust-separation"])
def test_warm_equals_cold_on_the_synthetic_suite(sequences, kw):
    assert run_sequences(sequences, **kw) == sum(len(seq) - 1 for seq in sequences) > 0


@pytest.mark.slow
def test_random_incumbents_on_the_synthetic_suite(sequences):
    # top_k=1 and ROWS rows as in the "separation" case, to reuse its programs (longer top
    # lists: the tie and bad-incumbent tests; the rows of -1 are ignored, as exhaustive's own padding)
    rng = np.random.default_rng(1)
    for seq in sequences[:8]:
        b = seq[1]
        cold = exhaustive(b, min_separation_mm=4.0, incumbent=rows_of(None))
        n = int(b.count)
        for inc in (rng.integers(0, n, (16, 4)), rng.integers(-3, n + 3, (3, 4)),
                    np.repeat(cold.top_indices[:1], 5, axis=0)):
            r = exhaustive(b, min_separation_mm=4.0, incumbent=rows_of(inc), count=False)
            same_answer(r, cold)
            certified(r)


@pytest.mark.slow
def test_no_feasible_grasp_with_an_incumbent(sequences):
    b = sequences[0][0]
    cold = exhaustive(b, min_separation_mm=1e3, incumbent=rows_of(None))  # (ROWS rows: the suite's programs)
    assert not cold.feasible
    r = exhaustive(b, min_separation_mm=1e3, incumbent=rows_of([0, 10, 20, 30]), count=False)
    same_answer(r, cold)


# ---------------------------------------------------------------- batches
@pytest.mark.slow
def test_batch_equals_per_frame(sequences):
    frames = [b for seq in sequences[:4] for b in seq]  # 8 frames of one bucket
    batch = pad_boundaries(frames)
    cold = [exhaustive(b, min_separation_mm=2.0, incumbent=rows_of(None)) for b in frames]  # (the suite's programs)
    prev = pad_boundaries([frames[max(i - 1, 0)] for i in range(len(frames))])
    inc = np.array(warm_incumbents(prev, np.stack([cold[max(i - 1, 0)].indices for i in range(len(frames))]),
                                   batch))
    inc[::len(sequences[0])] = -1  # the first frame of each sequence: cold
    assert check_incumbent(inc, (len(frames),)).shape[1] == ROWS  # (as exhaustive_batch pads it: the cold rows' program)
    cold_rows = np.full((len(frames), ROWS, 4), -1, np.int32)  # every frame cold (as None), one program with inc's
    for count, incumbents in ((False, cold_rows), (False, inc), (True, inc)):
        r = exhaustive_batch(batch, min_separation_mm=2.0, incumbents=incumbents, count=count)
        assert r.indices.shape == (len(frames), 4) and r.value.shape == (len(frames),)
        for i, c in enumerate(cold):
            same_answer(r.frame(i), c, counts=count)
            certified(r.frame(i))


@pytest.mark.slow
def test_batch_split_over_two_devices(tmp_path):
    """Two CPU devices (``use_cpu_cores``, before JAX starts: a fresh interpreter), 5 frames:
    the shares are 3 + 3 (the last frame repeated), the answer the one device's."""
    script = textwrap.dedent("""
        import json, sys
        import jax
        from jaxgrasp.ga.devices import use_cpu_cores
        use_cpu_cores(2)
        import numpy as np
        from jaxgrasp.boundary import Boundary, pad_boundaries
        from jaxgrasp.exact import exhaustive_batch
        from jaxgrasp.shapes import synthetic_suite
        suite = synthetic_suite(0, n_sequences=5, frames=1, spacing_mm=4.0)
        batch = pad_boundaries([Boundary.from_points(s[0]).repad(128) for s in suite.sequences])
        two = exhaustive_batch(batch, devices=2)
        one = exhaustive_batch(batch, devices=1)
        assert len(jax.devices()) == 2
        print(json.dumps(dict(two=two.indices.tolist(), one=one.indices.tolist(),
                              v2=two.value.tolist(), v1=one.value.tolist())))
    """)
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600,
                         check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    import json
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["two"] == got["one"] and got["v2"] == got["v1"]


# ---------------------------------------------------------------- recorded frames
def recorded_sequence(frames: int = 6):
    """The first frames of a recorded cell track, resampled every 2.5 mm (113-127 points):
    they fit the synthetic suite's 128 bucket, so the proofs reuse its compiled programs."""
    from jaxgrasp import datasets
    try:
        path = datasets.ctc_track_path()
    except datasets.DataNotFoundError as err:
        pytest.skip(f"recorded frames absent (../shared/data/ctc-u373): {err}")
    fbs = datasets.ctc_boundaries(path, resample_mm=2.5)[:frames]
    return [f.boundary.repad(128) for f in fbs if f.boundary is not None]


@pytest.mark.slow
@pytest.mark.parametrize("kw", [{}, {"objective": "epsilon", "min_separation_mm": 5.0, "normal_tolerance_deg": 3.0,
                                     "slide_tolerance_mm": 0.5}],
                         ids=["paper", "epsilon-robust-separation"])
def test_warm_equals_cold_on_recorded_frames(kw):
    seq = recorded_sequence()
    assert len(seq) >= 5
    assert run_sequences([seq], **kw) == len(seq) - 1


@pytest.mark.slow
def test_program_shares_cold_and_warm(compiles):
    """A cold call and a warm one with up to 8 incumbent rows share one compiled program."""
    b = rectangle()
    exhaustive(b, count=False)
    with compiles() as compiled:
        exhaustive(b, incumbent=np.arange(4), count=False)
        exhaustive(b, incumbent=np.tile(np.arange(4), (8, 1)), count=False)
    assert len(compiled) == 0

