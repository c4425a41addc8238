"""Warm-started tracking over frame sequences."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxgrasp as jg
from jaxgrasp import regrasp

#: Tracking's mechanics on the exact closure test alone (tests/test_robust.py has the margin).
EXACT = dict(normal_tolerance_deg=0.0, slide_tolerance_mm=0.0)
CFG = jg.GAConfig(stall_generations=120, max_generations=2000, polish="none", **EXACT)


BUCKET = 192


@pytest.fixture(scope="module")
def frames():
    suite = jg.synthetic_suite(1, n_sequences=4, frames=5, spacing_mm=2.0)
    return suite.sequence_boundaries(bucket=BUCKET)


def test_mapping_keeps_contacts_on_the_new_boundary(frames):
    a = jax.tree_util.tree_map(lambda x: x[0, 0], frames)
    b = jax.tree_util.tree_map(lambda x: x[0, 1], frames)
    idx = jnp.array([0, 7, 19, 33])
    for mapping in regrasp.MAPPINGS:
        m = regrasp.map_contacts(a, idx, b, mapping)
        assert m.shape == (4,)
        assert int(m.min()) >= 0 and int(m.max()) < int(b.count)
    # by position: the nearest new point, no farther than the deformation
    m = np.asarray(regrasp.map_contacts(a, idx, b, "position"))
    d = np.linalg.norm(np.asarray(b.points)[m] - np.asarray(a.points)[np.asarray(idx)], axis=1)
    assert d.max() < 8.0
    with pytest.raises(ValueError):
        regrasp.map_contacts(a, idx, b, "nearest")


@pytest.mark.slow
def test_warm_start_from_the_optimum_returns_it_at_once(frames):
    one = jax.tree_util.tree_map(lambda x: x[:1, :1], frames)  # one frame
    b = jax.tree_util.tree_map(lambda x: x[0, 0], frames)
    best = jg.solve(b, jg.GAConfig(stall_generations=300, **EXACT), jax.random.key(0))
    twice = jax.tree_util.tree_map(lambda x: jnp.concatenate([x, x], axis=1), one)  # same frame twice
    # frame 1 is the same shape: its warm start is frame 0's answer
    cfg = jg.GAConfig(stall_generations=300, **EXACT)
    r = jg.track(twice, cfg, jax.random.key(0), tracking=jg.TrackConfig(warm_stall_generations=5, warm_polish="triples"))
    assert r.grasp.indices[0, 1].tolist() == r.grasp.indices[0, 0].tolist()
    assert int(r.grasp.generations[0, 1]) <= 7
    assert float(r.grasp.objective[0, 1]) >= float(best.objective) * (1 - 1e-6)
    assert float(r.total_travel[0, 1]) == 0.0


@pytest.mark.slow
def test_warm_needs_fewer_generations_than_cold(frames):
    cold = jg.track(frames, CFG, jax.random.key(0), warm=False)
    warm = jg.track(frames, CFG, jax.random.key(0), warm=True)
    g_cold = np.asarray(cold.grasp.generations)[:, 1:]
    g_warm = np.asarray(warm.grasp.generations)[:, 1:]
    assert g_warm.mean() < g_cold.mean()
    assert np.all(np.asarray(warm.grasp.form_closure))
    assert np.all(np.asarray(cold.total_travel) >= 0) and np.all(np.asarray(warm.travel[:, 0]) == 0)


@pytest.mark.slow
def test_no_recompile_between_sequences_of_one_bucket(frames, compiles):
    jg.track(frames, CFG, jax.random.key(0), lengths=[5, 5, 5, 5])  # (lengths' int32 cast compiled too)
    other = jg.synthetic_suite(2, n_sequences=4, frames=5, spacing_mm=2.0).sequence_boundaries(
        bucket=BUCKET)
    with compiles() as compiled:
        jax.block_until_ready(jg.track(other, CFG.replace(mutation_rate=0.2), jax.random.key(1),
                                       lengths=[5, 4, 3, 5]))
    assert len(compiled) == 0


@pytest.mark.slow
def test_padded_frames_do_not_run_or_change_the_carry(frames):
    r = jg.track(frames, CFG, jax.random.key(0), lengths=[5, 3, 5, 1])
    valid = np.asarray(r.valid)
    assert valid[1].tolist() == [True, True, True, False, False]
    assert r.carry.indices[1].tolist() == r.grasp.indices[1, 2].tolist()
    assert r.carry.indices[3].tolist() == r.grasp.indices[3, 0].tolist()


@pytest.mark.slow
def test_chunks_give_the_same_answer_as_one_piece(frames):
    whole = jg.track(frames, CFG, jax.random.key(4))
    # frames 0-1 then 2-3: two chunks of one shape, so one compiled program for both
    a = jg.track(jax.tree_util.tree_map(lambda x: x[:, :2], frames), CFG, jax.random.key(4))
    b = jg.track(jax.tree_util.tree_map(lambda x: x[:, 2:4], frames), CFG, jax.random.key(4),
                 carry=a.carry, frame_offset=2)
    assert np.asarray(whole.grasp.indices[:, :2]).tolist() == np.asarray(a.grasp.indices).tolist()
    assert np.asarray(whole.grasp.indices[:, 2:4]).tolist() == np.asarray(b.grasp.indices).tolist()


@pytest.mark.slow
def test_a_chunk_that_starts_cold_and_one_that_starts_warm_share_one_program(frames, compiles):
    # frame 0 of the first chunk is cold (no carried grasp), every frame of the second warm:
    # one compiled program serves both (cold_first is data), with the answer of one piece
    whole = jg.track(frames, CFG, jax.random.key(5))
    first, second = (jax.tree_util.tree_map(lambda x: x[:, s], frames) for s in (slice(0, 2), slice(2, 4)))
    a = jg.track(first, CFG, jax.random.key(5))
    with compiles() as compiled:
        b = jax.block_until_ready(jg.track(second, CFG, jax.random.key(5), carry=a.carry, frame_offset=2))
    assert len(compiled) == 0
    assert np.asarray(whole.grasp.indices[:, 2:4]).tolist() == np.asarray(b.grasp.indices).tolist()
    assert np.asarray(whole.grasp.generations[:, :2]).tolist() == np.asarray(a.grasp.generations).tolist()


def test_the_warm_attempt_and_its_cold_retry_share_one_traced_ga(frames, monkeypatch):
    # the two attempts differ only in traced params and the polish: one GA in the program
    # (tracing only, nothing compiled), for the default config (polish triples, warm pairs)
    traced = []
    real = regrasp.run_frame
    monkeypatch.setattr(regrasp, "run_frame", lambda *a, **k: traced.append(1) or real(*a, **k))
    two = jax.tree_util.tree_map(lambda x: x[:1, :2], frames)
    static, args, kwargs = regrasp._track_arguments(two, jg.GAConfig(), jax.random.key(0))
    assert static["cold"].polish != static["warm"].polish  # the case that shares it across two polishes
    regrasp._track_jit.trace(*args, **(kwargs or {}), **static)
    assert len(traced) == 1


@pytest.mark.slow
def test_a_cold_first_frame_beside_carried_grasps_is_no_retry(frames):
    # a chunk whose carry lacks a grasp for one sequence starts that one cold, and only that
    # one: its dropped warm attempt (one generation, often infeasible) is no cold retry, and
    # the others go on warm, as each does alone with its own carry
    robust = jg.GAConfig(stall_generations=60, max_generations=400, polish="none")
    # the first chunk's two frames padded to the second's three (lengths 2: the carry and
    # the grasps of tracking two, measured): one compiled program for both chunks
    first, second = (jax.tree_util.tree_map(lambda x: x[:, s], frames) for s in ([0, 1, 1], slice(2, 5)))
    a = jg.track(first, robust, jax.random.key(7), streams=[0] * 4, lengths=[2] * 4)
    carry = a.carry._replace(have_prev=a.carry.have_prev.at[1].set(False))
    b = jg.track(second, robust, jax.random.key(7), carry=carry, frame_offset=2, streams=[0] * 4)
    assert not np.asarray(b.retried[1, 0])
    # frame 0 of sequence 1 is its cold search: its generations, not the warm attempt's one added
    assert (np.asarray(b.grasp.generations[:, 0]) > 1).all()
    for s in (0, 1):  # each as it is tracked alone, with its own carry (the answer: a batch
        # of another size may round a float32 margin differently in its last bit)
        alone = jg.track(jax.tree_util.tree_map(lambda x: x[s:s + 1], second), robust, jax.random.key(7),
                         carry=jax.tree_util.tree_map(lambda x: x[s:s + 1], carry), frame_offset=2, streams=[0])
        for field in ("indices", "objective", "violations", "generations"):
            got, want = getattr(b.grasp, field), getattr(alone.grasp, field)
            assert np.array_equal(np.asarray(got)[s], np.asarray(want)[0]), field
        assert np.array_equal(np.asarray(b.retried)[s], np.asarray(alone.retried)[0])


@pytest.mark.slow
def test_gathering_the_graspable_mask_changes_no_answer(frames):
    # every point graspable: the GA may skip the mask (its own program) or gather it (the
    # pipeline's one program a bucket); both give the same grasps, bit for bit
    assert frames.all_graspable()
    skip = jg.track(frames, CFG, jax.random.key(6))
    gather = jg.track(frames, CFG, jax.random.key(6), graspable_mask=True)
    for a, b in zip(jax.tree_util.tree_leaves(skip.grasp), jax.tree_util.tree_leaves(gather.grasp)):
        assert np.array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.slow
def test_travel_weight_reduces_travel(frames):
    free = jg.track(frames, CFG, jax.random.key(0))
    tight = jg.track(frames, CFG.replace(travel_weight=200.0), jax.random.key(0))
    assert float(np.asarray(tight.total_travel).sum()) <= float(np.asarray(free.total_travel).sum())


def test_track_rejects_bad_arguments(frames):
    with pytest.raises(ValueError, match="key"):
        jg.track(frames, CFG)
    with pytest.raises(ValueError, match="mapping"):
        jg.TrackConfig(mapping="closest")
    with pytest.raises(ValueError, match="lengths"):
        jg.track(frames, CFG, jax.random.key(0), lengths=[1, 2])
    with pytest.raises(ValueError, match="n_mutants"):
        jg.track(frames, CFG, jax.random.key(0), tracking=jg.TrackConfig(n_mutants=CFG.generation_size))
    with pytest.raises(TypeError, match="TrackConfig"):
        jg.track(frames, CFG, jax.random.key(0), tracking=CFG)


def test_the_default_warm_policy_shortens_the_stall_and_keeps_a_cheap_polish():
    cfg = jg.GAConfig()
    warm = jg.TrackConfig().warm_config(cfg)
    assert warm.stall_generations == cfg.stall_generations // 10
    assert (cfg.polish, warm.polish) == ("triples", "pairs")
    assert jg.TrackConfig().warm_config(jg.GAConfig.paper()).polish == "none"
    explicit = jg.TrackConfig(warm_stall_generations=7, warm_max_generations=50, warm_mutation_rate=0.5,
                              warm_polish="single").warm_config(cfg)
    assert (explicit.stall_generations, explicit.max_generations, explicit.mutation_rate, explicit.polish) == \
        (7, 50, 0.5, "single")


@pytest.mark.parametrize("table, match", [
    ({"warm_stall": 3}, "unknown"), ({"warm_stall_generations": 0}, "warm_stall_generations"),
    ({"warm_polish": "quads"}, "warm_polish"), ({"mutant_radius": -1}, "mutant_radius"),
    ({"warm_mutation_rate": 2}, "warm_mutation_rate")])
def test_track_config_tables_are_checked(table, match):
    with pytest.raises(ValueError, match=match):
        jg.TrackConfig.from_dict(table, "my.toml")
