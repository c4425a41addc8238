"""The paper's genetic algorithm (Gordy's GA.M 1.1x) as jit-compiled programs over genomes
and frames.

    config        GAConfig (presets, TOML), its static GAStructure and traced GAParams
    rng           counter-based random words from two seed words per frame
    arrays        array primitives written for XLA's CPU backend
    operators     drawing, decoding, selection, roulette, crossover, mutation
    fitness       the population fitness (the paper's objective on every genome)
    loop          one frame's state, one generation, one frame run to its stop
    pool          a batch of frames through a few slots (the work pool)
    local_search  the polish: exhaustive one-, two- and three-finger moves after the GA
    devices       device selection, the frames' split over devices, CPU cores as devices
    batch         solve_batch, solve, and the finalize of the results

Names are imported on first use: ``jaxgrasp.ga.config`` needs no JAX.
"""
from __future__ import annotations

from ..lazy import lazy_attributes

_EXPORTS = {
    **dict.fromkeys(["GAConfig", "GAParams", "GAStructure", "STOP_REASONS", "STOP_RUNNING", "STOP_STALL",
                     "STOP_MAX_GENERATIONS", "STOP_PROVEN", "ENCODINGS", "SELECTIONS", "ELITISMS", "POLISHES", "GENE_SAMPLINGS",
                     "read_toml"], "config"),
    **dict.fromkeys(["use_cpu_cores"], "devices"),
    **dict.fromkeys(["evaluate", "matched_travel"], "fitness"),
    **dict.fromkeys(["GAState", "init_state", "step", "run_frame"], "loop"),
    **dict.fromkeys(["polish", "POLISH_MOVES"], "local_search"),
    **dict.fromkeys(["POOL_SLOTS"], "pool"),
    **dict.fromkeys(["SolveResult", "finalize_frames", "solve", "solve_batch"], "batch"),
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_attributes(__name__, globals(), _EXPORTS)
