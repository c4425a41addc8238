"""The GA of one frame: its state, one generation (GA.M's iteration), and a run to its stop.

GA.M, as docs/design.md spells it out, per iteration t = 1, 2, ...:

1. evaluate all m genomes (t = 1: m genomes drawn uniformly, or seeded by ``init``);
2. elitism ``paper``: the worst genome of the new generation is replaced by the previous
   best (the paper's reading, default); ``gordy``: every 50 iterations the best so far
   replaces the last genome;
3. gain = max(best so far, generation best) - best so far; a gain above ``gain_tol``
   resets the no-gain counter, otherwise it grows by one; keep the best so far;
4. stop when the no-gain counter exceeds ``stall_generations`` or t reaches
   ``max_generations``;
5. reproduction by roulette; single-point crossover of genome i with genome i + m/2 with
   the crossover rate; every gene redrawn uniformly with the mutation rate.

Fitness is compared through ``objective.fitness``: feasible grasps by their value,
infeasible ones below all feasible ones, by their number of violations.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..contacts import ColumnTable, FrameLike, contact_columns
from .arrays import first_index, masked_row, reduce_leading, sort4
from .config import STOP_MAX_GENERATIONS, STOP_RUNNING, STOP_STALL, GAParams, GAStructure
from .fitness import evaluate, reach_of
from .operators import crossover, draw_genomes, encode, gene_distribution, mutate, roulette, selection_weights
from .rng import generation_uniforms

#: ``elitism="gordy"``: the best so far replaces the last genome every this many iterations.
GORDY_ELITE_PERIOD = 50


class GAState(NamedTuple):
    """The state of one frame's GA between generations."""

    genomes: jax.Array  # (m, 4) int32 positions, or (m, bucket) bool bits
    fitness: jax.Array  # (m,) of each genome (objective.fitness); None in the work pool
    best_genome: jax.Array  # (4,) or (bucket,)
    best_fitness: jax.Array  # ()
    generation: jax.Array  # () int32, generations evaluated
    stall: jax.Array  # () int32, generations without a gain
    stop_reason: jax.Array  # () int32, STOP_* (0 while running)
    seed: jax.Array  # (2,) uint32 seed words of the frame (uniform_stream)


def init_state(seed, count, bucket: int, structure: GAStructure, init=None) -> GAState:
    """The first generation (drawn, or seeded with ``init`` (k, 4) indices), not yet
    evaluated, of a frame of ``count`` points padded to ``bucket``; ``seed`` is the
    frame's two seed words (``seed_words``)."""
    m = structure.generation_size
    genomes = draw_genomes(seed, m, count, structure, bucket)
    if init is not None:
        seeds = encode(jnp.mod(init, count), structure, bucket)
        genomes = genomes.at[: seeds.shape[0]].set(seeds)
    return GAState(
        genomes=genomes,
        fitness=jnp.full((m,), -jnp.inf, jnp.float32),
        best_genome=genomes[0],
        best_fitness=jnp.float32(-jnp.inf),
        generation=jnp.int32(0),
        stall=jnp.int32(0),
        stop_reason=jnp.int32(STOP_RUNNING),
        seed=jnp.asarray(seed, jnp.uint32),
    )


def step(state: GAState, boundary: FrameLike, params: GAParams, structure: GAStructure, table=None,
         reference=None, gene_table=None) -> GAState:
    """One GA.M iteration: evaluate, elitism, gain and stall, stop test, reproduce."""
    m = structure.generation_size
    t = state.generation + 1
    genomes = state.genomes
    if structure.encoding == "positions":  # children are sorted here, where they are
        genomes = sort4(genomes)           # materialised: sorted inside the reproduction's
        # fusion, every gene would recompute all four mutated genes and their uniforms
    _, fit = evaluate(boundary, genomes, params, structure, table, reference, in_range=True)
    slots = np.arange(m, dtype=np.int32)
    if structure.elitism == "paper":  # the worst of the new generation <- previous best
        # (masks rather than scatters: a vmapped scatter is slow on the CPU)
        put = (slots == first_index(fit == reduce_leading(jnp.min, fit))) & (t > 1)
        genomes = jnp.where(put[:, None], state.best_genome[None], genomes)
        fit = jnp.where(put, state.best_fitness, fit)
    gen_best_fit = reduce_leading(jnp.max, fit)
    gen_best = first_index(fit == gen_best_fit)
    new_best_fit = jnp.maximum(state.best_fitness, gen_best_fit)
    gain = new_best_fit - state.best_fitness
    improved = gen_best_fit > state.best_fitness
    best_genome = jnp.where(improved, masked_row(genomes, gen_best), state.best_genome)
    stall = jnp.where(gain > params.gain_tol, 0, state.stall + 1)
    stop = jnp.where(
        stall > params.stall_generations,
        STOP_STALL,
        jnp.where(t >= params.max_generations, STOP_MAX_GENERATIONS, STOP_RUNNING),
    ).astype(jnp.int32)

    u_sel, u_cross, u_mut = generation_uniforms(state.seed, t, m)
    weights = selection_weights(fit, t, structure)
    parents = genomes[roulette(u_sel, weights)]
    children = crossover(u_cross, parents, params.crossover_rate, boundary.count, structure)
    children = mutate(u_mut, children, params.mutation_rate, boundary.count, structure, gene_table)
    if structure.elitism == "gordy":
        put = (slots == m - 1) & ((t % GORDY_ELITE_PERIOD) == 0)
        children = jnp.where(put[:, None], best_genome[None], children)
    return GAState(children, fit, best_genome, new_best_fit, t, stall, stop, state.seed)


def run_frame(seed, boundary, params, init, structure: GAStructure, reference=None) -> GAState:
    """Run the GA on one frame to its stop (``regrasp.track``'s frames; ``solve_batch`` runs
    its frames in a work pool instead, ``pool.solve_pool``).

    Args:
      seed: (2,) uint32 seed words (``rng.seed_words`` of a jax.random key).
      boundary: one ``Boundary``.
      params: ``GAParams`` (scalars).
      init: None or (k, 4) indices seeding the first k genomes.
      structure: the static ``GAStructure``.
      reference: None or (4, 2) points of the previous grasp (the travel term).

    Returns:
      The final ``GAState``.
    """
    table = ColumnTable(contact_columns(boundary, reach_of(boundary, params, structure)), 0)
    gene_table = gene_distribution(boundary, structure)
    state = init_state(seed, boundary.count, boundary.points.shape[-2], structure, init)
    return jax.lax.while_loop(lambda s: s.stop_reason == STOP_RUNNING,
                              lambda s: step(s, boundary, params, structure, table, reference, gene_table), state)
