"""The exact solver under robust closure where no grasp is feasible: the infeasible grasps are
ranked box by box from bounds (``exact.robust``), and the answer is brute force's."""
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp.closure import tolerance
from jaxgrasp.objective import PAPER_PENALTY, fitness, is_feasible_fitness, paper_terms

#: The GA's fitness of every quadruple i < j < k < l, jitted once for all the tests' shapes.
_brute = jax.jit(lambda b, q, angle, slide, sep: fitness(paper_terms(b, q, min_separation_mm=sep,
                                                                     robust=tolerance(angle, slide))))


def brute_top(b: jg.Boundary, angle: float, slide: float, sep: float, k: int):
    """The k best quadruples by the GA's fitness, ties to the lexicographically smaller."""
    quads = np.array(list(itertools.combinations(range(int(b.count)), 4)), np.int32)
    fit = np.asarray(_brute(b, jnp.asarray(quads), angle, slide, sep))
    order = np.argsort(-fit, kind="stable")[:k]  # combinations come in lexicographic order
    return quads[order], fit[order]


def polygon(seed: int, index: int, spacing: float) -> jg.Boundary:
    return jg.Boundary.from_points(jg.shapes.sample_polygon(jg.synthetic_suite(seed, n_sequences=4, frames=1)
                                                            .vertices[index][0], spacing))


@pytest.mark.slow  # over 5 s of CPU in the dev loop (-m 'not slow'), most of it compiling
@pytest.mark.parametrize("angle, slide, sep", [(20.0, 1.0, 0.0), (40.0, 1.0, 4.0)])
def test_no_feasible_grasp_ranks_the_infeasible_ones_as_brute_force(angle, slide, sep):
    """Closed grasps exist, none with the margin: the best is the one nearest robust closure
    (objective.fitness), with and without counts, one or three of them."""
    b = polygon(5, 1, 3.0)
    want_idx, want_fit = brute_top(b, angle, slide, sep, 3)
    assert not is_feasible_fitness(want_fit[0])  # nothing feasible...
    assert want_fit[0] > PAPER_PENALTY  # ...but a closed grasp short of the margin
    for count, k in ((False, 1), (False, 3), (True, 3)):  # counts: one program (the top list's path is shared)
        r = jg.exhaustive(b, normal_tolerance_deg=angle, slide_tolerance_mm=slide, min_separation_mm=sep,
                          top_k=k, count=count)
        assert not r.feasible
        assert r.top_indices.tolist() == want_idx[:k].tolist()
        assert r.top_fitness.tolist() == want_fit[:k].tolist()
        if count:
            assert r.n_feasible == 0


@pytest.mark.slow  # over 5 s (the quick loop's rule)
def test_no_closed_grasp_at_all_ranks_every_box():
    """A disc with its true normals has no closed grasp: every infeasible grasp has a fitness
    of -1e20 times its violations, so the bounds cannot spare a box and the lexicographically
    first grasp of the fewest violations is the answer."""
    t = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    disc = jg.Boundary.from_points(np.c_[20 * np.cos(t), 20 * np.sin(t)], normals=-np.c_[np.cos(t), np.sin(t)])
    want_idx, want_fit = brute_top(disc, 3.0, 0.5, 0.0, 3)
    r = jg.exhaustive(disc, normal_tolerance_deg=3.0, slide_tolerance_mm=0.5, top_k=3, count=False)
    assert r.top_indices.tolist() == want_idx.tolist() and r.top_fitness.tolist() == want_fit.tolist()


@pytest.mark.slow  # over 5 s of CPU in the dev loop (-m 'not slow'), most of it compiling
def test_robust_count_skips_only_boxes_without_a_robust_grasp():
    """The face filter (a robust grasp has every face beyond its own points' eta) leaves the
    robust count and the optimum brute force's."""
    b = polygon(5, 1, 3.0)
    quads = np.array(list(itertools.combinations(range(int(b.count)), 4)), np.int32)
    terms = jax.jit(lambda b, q: paper_terms(b, q, robust=tolerance(3.0, 0.5)))(b, jnp.asarray(quads))
    feasible = np.asarray(terms.violations) == 0
    r = jg.exhaustive(b, normal_tolerance_deg=3.0, slide_tolerance_mm=0.5)
    assert r.n_feasible == int(feasible.sum()) > 0
    value = np.where(feasible, np.asarray(terms.value), -np.inf)
    assert r.indices.tolist() == quads[int(np.argmax(value))].tolist()
