"""The GA: config validation, operators, determinism, stopping, no recompilation."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp import ga
from jaxgrasp.ga import arrays, local_search, operators, pool, rng

#: The GA's mechanics are tested on the exact closure test alone (no robust margin): its
#: stopping and scheduling do not depend on it (tests/test_robust.py has the margin).
EXACT = dict(normal_tolerance_deg=0.0, slide_tolerance_mm=0.0)
FAST = jg.GAConfig(stall_generations=60, max_generations=400, polish="none", **EXACT)


def rect(w=40, h=30):
    pts = [[x, 0] for x in range(w)] + [[w, y] for y in range(h)]
    pts += [[w - x, h] for x in range(w)] + [[0, h - y] for y in range(h)]
    return np.asarray(pts, float)


@pytest.fixture(scope="module")
def suite_small():
    return jg.synthetic_suite(0, n_sequences=3, frames=2, spacing_mm=4.0)


# ---------------------------------------------------------------- config
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(generation_size=61), "even"),
        (dict(generation_size=2), "even"),
        (dict(crossover_rate=1.5), "crossover_rate"),
        (dict(mutation_rate=-0.1), "mutation_rate"),
        (dict(max_generations=0), "max_generations"),
        (dict(stall_generations=-5), "stall_generations"),
        (dict(selection="tournament"), "unknown selection"),
        (dict(encoding="gray"), "unknown encoding"),
        (dict(elitism="none"), "unknown elitism"),
        (dict(polish="quads"), "unknown polish"),
        (dict(min_separation_mm=float("nan")), "min_separation_mm"),
    ],
)
def test_bad_config_values_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jg.GAConfig(**kwargs)


def test_paper_config_and_toml(tmp_path):
    paper = jg.GAConfig.paper()
    assert (paper.generation_size, paper.crossover_rate, paper.mutation_rate) == (60, 0.80, 0.12)
    assert (paper.max_generations, paper.stall_generations) == (5000, 1000)
    assert paper.selection == "paper" and paper.elitism == "paper"
    from jaxgrasp import configs

    shipped = configs.path("paper")  # shipped inside the package
    assert shipped.parent.name == "configs" and shipped.parent.parent.name == "jaxgrasp"
    assert jg.GAConfig.from_toml(shipped) == paper == jg.load_config("paper").ga
    bad = tmp_path / "bad.toml"
    bad.write_text("[ga]\ngeneration_size = 60\nmutation = 0.1\n")
    with pytest.raises(ValueError, match="unknown GA key"):
        jg.GAConfig.from_toml(bad)
    with pytest.raises(ValueError, match="not found"):
        jg.GAConfig.from_toml(tmp_path / "missing.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[ga\n")
    with pytest.raises(ValueError, match="TOML"):
        jg.GAConfig.from_toml(broken)


# ---------------------------------------------------------------- operators
def test_encode_decode_roundtrip():
    s = jg.GAConfig(encoding="bitstring").structure()
    idx = jnp.array([[3, 17, 40, 63], [0, 1, 2, 5]])
    bits = operators.encode(idx, s, 64)
    assert bits.shape == (2, 64) and bits.sum(axis=-1).tolist() == [4, 4]
    back, bad = operators.decode(bits, s)
    assert back.tolist() == idx.tolist() and not bad.any()
    three = bits.at[0, 3].set(False)
    assert bool(operators.decode(three, s)[1][0])  # three ones: infeasible (u1)


def test_crossover_swaps_tails_and_keeps_genes():
    s = jg.GAConfig().structure()
    g = jnp.array([[0, 1, 2, 3], [4, 5, 6, 7], [10, 11, 12, 13], [14, 15, 16, 17]])
    u = jnp.array([[0.0, 0.99], [0.5, 0.5]])  # pair 0 crosses (cut at 2), pair 1 does not
    out = operators.crossover(u, g, 0.8, jnp.int32(100), s)
    assert out[0].tolist() == [0, 1, 12, 13] and out[2].tolist() == [10, 11, 2, 3]
    assert out[1].tolist() == [4, 5, 6, 7] and out[3].tolist() == [14, 15, 16, 17]


def test_mutation_rate_is_respected():
    s = jg.GAConfig().structure()
    g = jnp.zeros((4000, 4), jnp.int32)
    u = jax.random.uniform(jax.random.key(0), (3, 4000, 4))
    out = operators.mutate(u, g, 0.12, jnp.int32(1000), s)
    changed = float(jnp.mean(out != 0))
    assert 0.11 < changed < 0.13
    assert int(out.max()) < 1000


@pytest.mark.slow
def test_roulette_follows_weights_and_handles_zeros():
    w = jnp.array([0.0, 1.0, 3.0, 0.0])
    u = jax.random.uniform(jax.random.key(1), (4,))
    # the 3000 draws of keys 0..2999 in one program (vmapped: the same uniforms and picks as
    # 3000 calls one by one, without 3000 dispatches of each operation)
    draws = jax.jit(jax.vmap(lambda k: operators.roulette(jax.random.uniform(jax.random.key(k), (4,)), w)))
    picks = np.asarray(draws(jnp.arange(3000))).ravel()
    freq = np.bincount(picks, minlength=4) / len(picks)
    assert freq[0] == 0 and freq[3] == 0 and abs(freq[2] - 0.75) < 0.02
    uniform = np.asarray(operators.roulette(u, jnp.zeros(4)))
    assert uniform.min() >= 0 and uniform.max() <= 3


def test_paper_selection_loses_pressure_among_feasible():
    """The pitfall of docs/design.md: with -1e20 penalties, f - min f is the same for every
    feasible genome in float32; the 'feasible' selection keeps the differences."""
    keys = jnp.array([6000.0, 6500.0, 7000.0, -1e20, -2e20, -1e20], jnp.float32)
    w_paper = operators.selection_weights(keys, jnp.int32(1), jg.GAConfig(selection="paper").structure())
    assert float(w_paper[0]) == float(w_paper[2])
    w_fixed = operators.selection_weights(keys, jnp.int32(1), jg.GAConfig(selection="feasible").structure())
    assert float(w_fixed[2]) > float(w_fixed[1]) > float(w_fixed[0]) == 0.0
    assert float(w_fixed[3]) == 0.0


def test_uniforms_are_uniform_and_differ_between_generations():
    seed = jnp.array([1, 2], jnp.uint32)
    a = rng.generation_uniforms(seed, jnp.int32(1), 60)
    b = rng.generation_uniforms(seed, jnp.int32(2), 60)
    flat = np.concatenate([np.ravel(x) for x in a])
    assert 0 <= flat.min() and flat.max() < 1 and abs(flat.mean() - 0.5) < 0.05
    assert not np.array_equal(np.asarray(a[0]), np.asarray(b[0]))


def test_seed_words_differ_between_keys_and_folds():
    words = {tuple(np.asarray(rng.seed_words(jax.random.key(k))).tolist()) for k in range(50)}
    assert len(words) == 50
    s = rng.seed_words(jax.random.key(0))
    folds = {tuple(np.asarray(rng.fold_seed(s, n)).tolist()) for n in range(50)}
    assert len(folds) == 50
    u = np.asarray(rng.uniform_stream(s, 0, 20000))
    assert abs(u.mean() - 0.5) < 0.01 and abs(np.mean(u < 0.1) - 0.1) < 0.01


def test_matched_travel_picks_the_best_assignment():
    ref = jnp.array([[0.0, 0], [10, 0], [10, 10], [0, 10]])
    pts = ref[jnp.array([2, 3, 0, 1])] + jnp.array([1.0, 0])
    per, total = ga.matched_travel(pts, ref)
    np.testing.assert_allclose(np.asarray(per), 1.0, rtol=1e-6)
    assert abs(float(total) - 4.0) < 1e-5


# ---------------------------------------------------------------- solving
@pytest.mark.slow
def test_solve_finds_a_form_closure_grasp_and_is_deterministic():
    b = jg.Boundary.from_points(rect())
    r1 = jg.solve(b, FAST, jax.random.key(3))
    r2 = jg.solve(b, FAST, jax.random.key(3))
    assert bool(r1.form_closure) and int(r1.violations) == 0
    assert float(r1.epsilon) > 0
    assert r1.indices.tolist() == r2.indices.tolist()
    assert float(r1.objective) == float(r2.objective)
    # the answer is what the kernels say of it
    assert float(r1.objective) == float(jg.paper_objective(b, r1.indices))
    np.testing.assert_array_equal(np.asarray(r1.points), np.asarray(b.points)[np.asarray(r1.indices)])


@pytest.mark.slow
def test_stopping_rules(suite_small):
    bs = suite_small.boundaries()
    # (FAST's structure: the program of the other batch tests; stopping does not depend on the margin)
    r = jg.solve_batch(bs, FAST.replace(stall_generations=30, max_generations=5000), jax.random.key(0))
    assert np.all(np.asarray(r.stop_reason) == ga.STOP_STALL)
    assert np.all(np.asarray(r.generations) > 31)
    r = jg.solve_batch(bs, FAST.replace(stall_generations=1000, max_generations=40), jax.random.key(0))
    assert np.all(np.asarray(r.stop_reason) == ga.STOP_MAX_GENERATIONS)
    assert np.all(np.asarray(r.generations) == 40)


@pytest.mark.slow
def test_batch_equals_frames_one_by_one(suite_small):
    bs = suite_small.boundaries()
    keys = jax.random.split(jax.random.key(5), bs.points.shape[0])
    batch = jg.solve_batch(bs, FAST, keys)
    for i in range(bs.points.shape[0]):
        one = jg.solve(bs.select(i), FAST, keys[i])
        assert one.indices.tolist() == batch.indices[i].tolist()
        assert int(one.generations) == int(batch.generations[i])


@pytest.mark.slow
def test_history_is_monotone(suite_small):
    bs = suite_small.boundaries()
    r = jg.solve_batch(bs, FAST, jax.random.key(0), history=True)
    h = np.asarray(r.history)
    assert h.shape == (bs.points.shape[0], FAST.max_generations)
    for row, n in zip(h, np.asarray(r.generations)):
        run = row[:n]
        assert np.all(np.diff(run) >= 0)
        assert np.all(np.isinf(row[n:]))


@pytest.mark.slow  # over 5 s (the quick loop's rule)
def test_rates_and_limits_do_not_recompile(suite_small, compiles):
    bs = suite_small.boundaries()
    jg.solve_batch(bs, FAST, jax.random.key(0))
    with compiles() as compiled:
        for cfg in (FAST.replace(mutation_rate=0.3, crossover_rate=0.5),
                    FAST.replace(stall_generations=20, max_generations=100, min_separation_mm=3.0)):
            jax.block_until_ready(jg.solve_batch(bs, cfg, jax.random.key(1)))
    assert len(compiled) == 0


@pytest.mark.slow
def test_per_frame_params_sweep(suite_small):
    bs = suite_small.boundaries()
    n = bs.points.shape[0]
    params = FAST.params()._replace(max_generations=jnp.arange(10, 10 + n, dtype=jnp.int32),
                                    stall_generations=jnp.full((n,), 10_000, jnp.int32))
    r = jg.solve_batch(bs, FAST, jax.random.key(0), params=params)
    assert np.asarray(r.generations).tolist() == list(range(10, 10 + n))


@pytest.mark.slow
def test_init_seeds_the_first_generation():
    b = jg.Boundary.from_points(rect())
    best = jg.solve(b, jg.GAConfig(stall_generations=200), jax.random.key(0))
    cfg = jg.GAConfig(stall_generations=5, max_generations=6, mutation_rate=0.0, crossover_rate=0.0,
                      polish="none")
    seeded = jg.solve(b, cfg, jax.random.key(9), init=best.indices[None])
    assert float(seeded.objective) >= float(best.objective)


@pytest.mark.slow
def test_min_separation_is_respected():
    b = jg.Boundary.from_points(rect())
    r = jg.solve(b, jg.GAConfig(min_separation_mm=12.0, stall_generations=150), jax.random.key(0))
    p = np.asarray(r.points)
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)[np.triu_indices(4, 1)]
    assert int(r.violations) == 0 and d.min() >= 12.0


@pytest.mark.slow
def test_polish_never_lowers_the_fitness():
    b = jg.Boundary.from_points(rect())
    p = jg.GAConfig().params()
    for start in ([1, 40, 75, 110], [5, 50, 80, 130]):
        _, fit0 = ga.evaluate(b, jnp.array([start]), p, jg.GAConfig().structure())
        idx, fit, n = ga.polish(b, jnp.array(start), p, moves=2)
        assert float(fit) >= float(fit0[0])
        assert int(n) >= 1


def test_solve_rejects_bad_arguments():
    b = jg.Boundary.from_points(rect())
    with pytest.raises(ValueError, match="key"):
        jg.solve(b, FAST)
    with pytest.raises(ValueError, match="batched"):
        jg.solve_batch(b, FAST, jax.random.key(0))
    batch = jg.pad_boundaries([rect(), rect(30, 20)])
    with pytest.raises(ValueError, match="init"):
        jg.solve_batch(batch, FAST, jax.random.key(0), init=jnp.zeros((2, 3)))
    with pytest.raises(ValueError, match="keys"):
        jg.solve_batch(batch, FAST, jnp.zeros((2, 2), jnp.uint32))



@pytest.mark.slow
def test_the_work_pool_gives_every_frame_its_own_answer():
    """A batch larger than its slots hands stopped frames' slots to the next ones: the
    answer is the same, bit for bit, for any number of slots (a sweep result must not
    depend on how it was scheduled)."""
    b = jg.pad_boundaries([rect(40 + 3 * i, 30 - i) for i in range(9)])
    cfg = FAST.replace(stall_generations=40)
    one = jg.solve_batch(b, cfg, jax.random.key(7), slots=9, history=True)
    few = jg.solve_batch(b, cfg, jax.random.key(7), slots=2, history=True)
    for name in ("indices", "objective", "generations", "stop_reason", "history"):
        np.testing.assert_array_equal(np.asarray(getattr(one, name)), np.asarray(getattr(few, name)))
    assert len(set(np.asarray(one.generations).tolist())) > 1  # frames stop at different generations
    with pytest.raises(ValueError, match="slots"):
        jg.solve_batch(b, cfg, jax.random.key(7), slots=0)


def _fields(r):
    return {k: np.asarray(v) for k, v in r._asdict().items() if v is not None}


@pytest.mark.slow
def test_frames_split_over_devices_give_the_same_answer_bit_for_bit():
    """Split over two devices (one work pool each; 5 frames, so the last is repeated to
    fill the second share) or on one, with every per-frame input: the same results."""
    if jax.local_device_count() < 2:
        pytest.skip("needs two devices (tests/conftest.py calls jaxgrasp.use_cpu_cores(2))")
    b = jg.pad_boundaries([rect(40 + 3 * i, 30 - i) for i in range(5)])
    cfg = FAST.replace(stall_generations=30)
    n = 5
    params = cfg.params()._replace(min_separation_mm=np.float32([0, 4, 8, 12, 16]),
                                   max_generations=np.int32([400, 50, 400, 60, 400]))
    init = np.tile(np.int32([[[1, 40, 75, 110]]]), (n, 1, 1))
    for keys in (jax.random.key(3), jax.random.split(jax.random.key(3), n)):
        kw = dict(params=params, init=init, history=True, slots=2)
        one = _fields(jg.solve_batch(b, cfg, keys, devices=1, **kw))
        two = _fields(jg.solve_batch(b, cfg, keys, devices=2, **kw))
        assert one.keys() == two.keys() and one["indices"].shape == (n, 4)
        for name in one:
            np.testing.assert_array_equal(one[name], two[name], err_msg=name)
        assert np.asarray(one["generations"])[[1, 3]].tolist() == [50, 60]
    # the split did happen, and a chosen device is the one that runs the batch (the loop's
    # inputs: its compiled programs where the devices are the same)
    d0, d1 = jax.local_devices()[:2]
    assert jg.solve_batch(b, cfg, keys, devices=2, **kw).indices.devices() == {d0, d1}
    assert jg.solve_batch(b, cfg, keys, devices=1, **kw).indices.devices() == {d0}
    split = jg.solve_batch(b, cfg, keys, devices=[d1, d0], **kw)
    kw["init"] = split.indices[:, None]  # (init on both devices)
    alone = jg.solve_batch(b, cfg, keys, devices=d1, **kw)
    assert alone.indices.devices() == {d1}
    with pytest.raises(ValueError, match="duplicates"):
        jg.solve_batch(b, cfg, keys, devices=[d0, d0])
    with pytest.raises(ValueError, match="devices"):
        jg.solve_batch(b, cfg, keys, devices=0)
    with pytest.raises(ValueError, match="devices"):
        jg.solve_batch(b, cfg, keys, devices=jax.local_device_count() + 1)
    with pytest.raises(ValueError, match="devices"):
        jg.solve_batch(b, cfg, keys, devices=["cpu"])


@pytest.mark.slow
def test_per_frame_params_reach_the_results():
    """A per-frame min_separation_mm (a sweep in one program) is the one each frame's
    results are computed with, through the polish and finalize: 1000 mm leaves no
    feasible grasp on a 40 x 30 mm rectangle."""
    b = jg.pad_boundaries([rect()] * 3)
    cfg = jg.GAConfig(stall_generations=60, max_generations=300)  # (with the default polish)
    seps = [0.0, 12.0, 1000.0]
    r = jg.solve_batch(b, cfg, jax.random.key(0), params=cfg.params()._replace(min_separation_mm=np.float32(seps)))
    assert np.asarray(r.objective).shape == (3,)
    for i, sep in enumerate(seps):
        terms = jg.paper_terms(b.select(i), r.indices[i], min_separation_mm=sep)
        assert int(r.violations[i]) == int(terms.violations) and float(r.value[i]) == float(terms.value)
    assert np.asarray(r.violations).tolist()[0] == 0 and int(r.violations[2]) > 0


def test_use_cpu_cores_must_come_before_jax_starts():
    jax.numpy.zeros(1).block_until_ready()  # JAX has started
    with pytest.raises(RuntimeError, match="before JAX's first operation"):
        jg.use_cpu_cores(jax.local_device_count() + 1)  # (the same count again is no change)
    with pytest.raises(ValueError, match="positive integer"):
        jg.use_cpu_cores(0)


@pytest.mark.slow
def test_triples_polish_finds_three_finger_moves_pairs_cannot():
    """Shape 41 of the synthetic suite: the GA with the pair polish ends with two fingers in
    each of two corners, 0.9% below the optimum, on every seed tried; the three-finger
    search reaches the optimum (found by exhaustive enumeration, tests/test_exhaustive.py)."""
    from jaxgrasp.exact import exhaustive

    b = jg.synthetic_suite(0, spacing_mm=1.0).boundaries().select(41)
    p = jg.GAConfig(**EXACT).params()
    start = jnp.array([3, 82, 88, 202])  # the pair-polished GA answer
    idx2, key2, _ = ga.polish(b, start, p, moves=2)
    idx3, key3, _ = ga.polish(b, start, p, moves=3)
    best = float(exhaustive(b).objective)
    assert float(key2) < best * (1 - 1e-3)
    assert float(key3) >= best * (1 - 1e-6)


def test_unordered_pairs_enumerate_each_placement_once():
    k = jnp.arange(0, 331 * 332 // 2, dtype=jnp.int32)
    got = np.asarray(local_search.unordered_pair(k))
    want = np.array([(x, y) for y in range(331) for x in range(y + 1)])
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("m", [4, 6, 60, 64, 74, 100])
def test_reductions_over_the_genomes_match_numpy(m):
    """``reduce_leading`` (blocks of at most 32, then combined) is the plain reduction."""
    x = np.random.default_rng(m).normal(size=(m, 3, 5)).astype(np.float32)
    for reduce, ref in ((jnp.min, np.min), (jnp.max, np.max)):
        np.testing.assert_array_equal(np.asarray(arrays.reduce_leading(reduce, jnp.asarray(x))), ref(x, axis=0))
    ints = (x * 100).astype(np.int32)
    np.testing.assert_array_equal(np.asarray(arrays.reduce_leading(jnp.sum, jnp.asarray(ints))), ints.sum(axis=0))
    mask = x > 1.5
    np.testing.assert_array_equal(np.asarray(arrays.reduce_leading(jnp.any, jnp.asarray(mask))), mask.any(axis=0))
    assert int(arrays.first_index(jnp.asarray(np.arange(m) == m - 2))) == m - 2
    assert int(arrays.first_index(jnp.zeros(m, bool))) == m


@pytest.mark.slow
def test_batch_results_are_the_kernels_of_the_chosen_grasps(suite_small):
    """Every field of a batch result is what the public kernels give for its grasp on its
    own frame (the results are gathered for all frames at once from one table)."""
    b = suite_small.boundaries()
    r = jg.solve_batch(b, FAST, jax.random.key(3))
    n = b.points.shape[0]
    assert n > 2
    for f in range(n):
        one, idx = b.select(f), r.indices[f]
        terms = jg.paper_terms(one, idx)
        np.testing.assert_array_equal(np.asarray(r.points[f]), np.asarray(one.points[idx]))
        np.testing.assert_array_equal(np.asarray(r.normals[f]), np.asarray(one.normals[idx]))
        assert float(r.value[f]) == float(terms.value) and int(r.violations[f]) == int(terms.violations)
        assert float(r.objective[f]) == float(jg.paper_objective(one, idx))
        assert bool(r.form_closure[f]) == bool(jg.form_closure(one, idx))
        assert bool(r.accessibility_closure[f]) == bool(jg.accessibility_closure(one, idx))
        np.testing.assert_allclose(float(r.epsilon[f]), float(jg.epsilon_quality(one, idx)), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("encoding", ["positions", "bitstring"])
def test_free_pool_slots_have_the_shapes_of_a_started_frame(encoding):
    """The pool's free slots (numpy zeros, written out by hand) match what ``init_state``
    gives a frame, field by field, with the slot axis in front (and no last fitness)."""
    structure = jg.GAConfig(encoding=encoding).structure()
    k, bucket = 3, 64
    free = pool.free_slots(k, structure, bucket)
    started = jax.eval_shape(lambda s: ga.init_state(s, jnp.int32(50), bucket, structure), jnp.zeros(2, jnp.uint32))
    for name in ga.GAState._fields:
        if name == "fitness":
            assert free.fitness is None
            continue
        want, got = getattr(started, name), getattr(free, name)
        assert got.shape == (k,) + want.shape and got.dtype == want.dtype, name
