"""Contacts never on the frame's edge: an object cut off by the camera's field of view has
part of its traced outline on the image border, which is the frame's edge, not the
object's (the object goes on beyond it). ``vision`` marks those points not graspable
(``Boundary.graspable``) and every solver's feasibility (``objective.terms_of_contacts``'
u5, the triple codes of ``exhaustive``, the refined positions, the warm starts) keeps
contacts off them."""
import itertools

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp import vision
from jaxgrasp.boundary import Boundary, pad_boundaries
from jaxgrasp.refine import contacts_at, refine, refine_frames
from jaxgrasp.regrasp import map_contacts

H = W = 100
#: The bucket of the cut hexagon's boundaries (182-189 points, both models): the smaller
#: boundaries here are padded to it (``repad``: the same points and mask), so that every
#: solve and proof of a config runs one compiled program.
BUCKET = 192
MODELS = ("pixels", "subpixel")
CONFIGS = {"default": jg.GAConfig(), "paper": jg.GAConfig.paper()}


def cut_hexagon(shift: float = 0.0, centre: float = 15.0) -> np.ndarray:
    """A light 100 x 100 frame with a dark hexagon (circumradius 36 px) centred ``centre``
    px from its left edge: the edge cuts the hexagon's left part off along column 0."""
    img = np.full((H, W), 220, np.uint8)
    t = np.radians(20.0 + 60.0 * np.arange(6))
    poly = np.array([centre + shift, 50.0]) + 36.0 * np.c_[np.cos(t), np.sin(t)]
    cv2.fillPoly(img, [np.round(poly * 16).astype(np.int32)], 20, lineType=cv2.LINE_AA, shift=4)
    return cv2.GaussianBlur(img, (0, 0), 0.8)


def on_edge(b: Boundary) -> np.ndarray:
    """(N,) which of a 1 mm/px frame boundary's points lie in the frame's outermost pixels
    (computed from the points alone, not from ``graspable``)."""
    p = np.asarray(b.points)[: int(b.count)]
    col, row = p[:, 0], H - 1 - p[:, 1]
    return (col < 0.5) | (row < 0.5) | (col > W - 1.5) | (row > H - 1.5)


def robust_kwargs(config: jg.GAConfig) -> dict:
    return {"min_separation_mm": config.min_separation_mm, "normal_tolerance_deg": config.normal_tolerance_deg,
            "slide_tolerance_mm": config.slide_tolerance_mm}


@pytest.fixture(scope="module")
def cut():
    """The cut-off hexagon's boundary in both models."""
    out = {}
    for model in MODELS:
        fb = vision.frame_boundary(cut_hexagon(), model=model)
        assert fb.ok and fb.touches_border, fb.reason
        out[model] = fb.boundary
    return out


@pytest.mark.parametrize("model", MODELS)
def test_vision_marks_the_points_on_the_frames_edge(cut, model):
    b = cut[model]
    edge = on_edge(b)
    assert 20 < edge.sum() < int(b.count) // 2  # the cut: a side of the frame, 70 px long
    off = np.asarray(b.graspable)[: int(b.count)]
    assert not off[edge].any()  # (the sub-pixel model also leaves out the corners it cannot resolve)
    border_only = vision.frame_boundary(cut_hexagon(), model=model, resolution=None).boundary
    np.testing.assert_array_equal(~np.asarray(border_only.graspable)[: int(border_only.count)], on_edge(border_only))
    whole = vision.frame_boundary(cut_hexagon(centre=50.0), model=model, resolution=None)  # inside the frame
    assert whole.ok and not whole.touches_border
    assert bool(np.all(np.asarray(whole.boundary.graspable)))


@pytest.mark.slow
def test_resampling_carries_the_mask():
    fb = vision.frame_boundary(cut_hexagon(), model="pixels", resample_mm=2.0)
    b = fb.boundary
    graspable = np.asarray(b.graspable)[: int(b.count)]
    assert not graspable[on_edge(b)].any()
    p = np.asarray(b.points)[: int(b.count)]
    assert np.all(p[~graspable, 0] < 2.0)  # only the cut (column 0) and its ends are marked
    r = jg.solve(b.repad(BUCKET), jg.GAConfig.paper(), jax.random.key(0))
    assert int(r.violations) == 0 and graspable[np.asarray(r.indices)].all()


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_solve_and_exhaustive_keep_contacts_off_the_edge(cut, model, name):
    b, config = cut[model], CONFIGS[name]
    edge = on_edge(b)
    best = jg.exhaustive(b, config.objective, **robust_kwargs(config))
    assert best.violations == 0 and not edge[best.indices].any()  # a feasible grasp off the edge exists
    # without the mask the optimum would hold on to the cut
    unmasked = jg.exhaustive(b._replace(graspable=jnp.ones_like(b.graspable)), config.objective,
                             **robust_kwargs(config))
    assert edge[unmasked.indices].any() and unmasked.value > best.value
    r = jg.solve(b, config, jax.random.key(1))
    assert not edge[np.asarray(r.indices)].any()
    assert int(r.violations) == 0


@pytest.mark.slow
def test_exhaustive_counts_as_the_objective_does():
    """On a small polygon with a mask, exhaustive's count and optimum are those of
    ``paper_terms`` on every quadruple (the one definition of feasibility)."""
    t = np.linspace(0, 2 * np.pi, 26, endpoint=False)
    pts = np.c_[20 * np.cos(t) + 3 * np.cos(3 * t), 12 * np.sin(t)]
    mask = np.ones(len(pts), bool)
    mask[[0, 1, 2, 12, 13]] = False
    b = Boundary.from_points(pts, graspable=mask, window=1)
    quads = jnp.asarray(list(itertools.combinations(range(len(pts)), 4)), jnp.int32)
    terms = jg.paper_terms(b, quads)
    feasible = np.asarray(terms.violations) == 0
    best = jg.exhaustive(b, tile=8)
    assert best.n_feasible == int(feasible.sum()) > 0
    value = np.where(feasible, np.asarray(terms.value), -np.inf)
    assert best.value == value.max()
    assert mask[best.indices].all()
    on_masked = ~mask[np.asarray(quads)].all(axis=1)
    assert not feasible[on_masked].any() and (np.asarray(terms.violations)[on_masked] >= 1).all()


@pytest.mark.slow
def test_the_fitness_skips_the_mask_only_where_it_is_all_true(cut):
    """``GAStructure.masked=False`` (what solve_batch and track set when every point is
    graspable) drops u5's gather and nothing else: the same terms and fitness where the
    mask is all true."""
    from jaxgrasp.ga.fitness import evaluate

    whole = vision.frame_boundary(cut_hexagon(centre=50.0), model="pixels").boundary
    assert whole.all_graspable() and not cut["pixels"].all_graspable()
    config = jg.GAConfig()
    genomes = jnp.asarray(np.random.default_rng(0).integers(0, int(whole.count), (500, 4)), jnp.int32)
    masked, plain = (evaluate(whole, genomes, config.params(), config.structure()._replace(masked=m))
                     for m in (True, False))
    for a, b in zip(jax.tree_util.tree_leaves(masked), jax.tree_util.tree_leaves(plain)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.slow
def test_a_mask_with_three_graspable_points_leaves_no_feasible_grasp():
    sq = [[x, 0] for x in range(0, 20, 2)] + [[20, y] for y in range(0, 12, 2)] + \
         [[20 - x, 12] for x in range(0, 20, 2)] + [[0, 12 - y] for y in range(0, 12, 2)]
    mask = np.zeros(len(sq), bool)
    mask[[0, 10, 16]] = True  # three corners
    b = Boundary.from_points(sq, graspable=mask, window=1).repad(BUCKET)
    config = jg.GAConfig.paper().replace(stall_generations=50)
    r = jg.solve(b, config, jax.random.key(0))
    assert int(r.violations) > 0
    e = jg.exhaustive(b)
    assert e.n_feasible == 0 and e.violations > 0
    out = refine(b, jnp.asarray([0, 5, 10, 16]), config.params(), config.structure())
    assert not bool(out.improved)


def test_repad_and_pad_boundaries_keep_the_mask():
    sq = np.array([[0, 0], [0, 0], [5, 0], [10, 0], [10, 10], [0, 10], [0, 0]], float)  # a duplicate, closed
    mask = np.array([True, True, False, True, True, True, True])
    b = Boundary.from_points(sq, graspable=mask, window=1)
    assert int(b.count) == 5 and np.asarray(b.graspable)[:5].tolist() == [True, False, True, True, True]
    ccw = Boundary.from_points(sq[::-1], graspable=mask[::-1], window=1)  # clockwise: reordered, mask follows
    flags = dict(zip(map(tuple, np.asarray(ccw.valid_points()).tolist()), np.asarray(ccw.graspable)[:5]))
    assert not flags[(5.0, 0.0)] and sum(flags.values()) == 4
    wide = b.repad(128)
    assert wide.graspable.dtype == jnp.bool_
    np.testing.assert_array_equal(np.asarray(wide.graspable), np.asarray(b.graspable)[np.arange(128) % 5])
    batch = pad_boundaries([b, Boundary.from_points(sq[:-1], window=1)], bucket=128)
    np.testing.assert_array_equal(np.asarray(batch.graspable[0]), np.asarray(wide.graspable))
    assert bool(np.all(np.asarray(batch.graspable[1])))
    np.testing.assert_array_equal(np.asarray(batch.repad(64).graspable[0]), np.asarray(b.graspable))
    with pytest.raises(ValueError, match="graspable"):
        Boundary.from_points(sq, graspable=mask[:-1])


@pytest.mark.slow
@pytest.mark.parametrize("model", MODELS)
def test_refine_keeps_contacts_off_the_edge(cut, model):
    b, config = cut[model], jg.GAConfig()
    edge = on_edge(b)
    r = jg.solve(b, config, jax.random.key(2))
    out = refine(b, r.indices, config.params(), config.structure())
    assert not edge[np.asarray(out.indices)].any()
    assert bool(np.all(np.asarray(jnp.stack(contacts_at(b, out.position).graspable))))
    batch = jax.tree_util.tree_map(lambda x: x[None], b)
    refined = refine_frames(batch, jax.tree_util.tree_map(lambda x: x[None], r), config)
    assert not edge[np.asarray(refined.indices[0])].any() and int(refined.violations[0]) == 0


@pytest.mark.slow
def test_track_and_its_warm_starts_keep_contacts_off_the_edge():
    frames = [vision.frame_boundary(cut_hexagon(shift=s), model="subpixel") for s in (0.0, 0.7, 1.4)]
    assert all(fb.ok and fb.touches_border for fb in frames)
    boundaries = [fb.boundary for fb in frames]
    seq = pad_boundaries(boundaries, shape=(1, len(frames)))
    out = jg.track(seq, jg.GAConfig(), jax.random.key(3))
    for t, b in enumerate(boundaries):
        edge = on_edge(b)
        assert not edge[np.asarray(out.grasp.indices[0, t])].any(), t
        assert int(out.grasp.violations[0, t]) == 0
        if t:  # the previous grasp mapped onto this frame: the warm start
            assert not edge[np.asarray(out.mapped_indices[0, t])].any(), t
    # a grasp on the cut of an unmasked boundary maps onto points off the next frame's cut
    a, b = boundaries[0], boundaries[1]
    on_cut = np.flatnonzero(on_edge(a))[[0, 10, 20, 30]]
    mapped = map_contacts(a._replace(graspable=jnp.ones_like(a.graspable)), jnp.asarray(on_cut), b)
    assert not on_edge(b)[np.asarray(mapped)].any()
