"""One chunk of the paper's sweep (4000 rows, ``execute_chunk``) timed twice in this process
on N CPU devices: the measurement behind ``core_claims`` (docs/performance.md, "Ray past one
machine"). Run two at once, unpinned and pinned, to see XLA's threads contend:

    python experiments/bench_chunk_cores.py 2
    python experiments/bench_chunk_cores.py 1 & python experiments/bench_chunk_cores.py 1; wait
    taskset -c 0 python experiments/bench_chunk_cores.py 1 & taskset -c 1 python experiments/bench_chunk_cores.py 1; wait

Prints: devices, run, wall seconds, the chunk's solve seconds, its generations.
"""
import sys
import time

import jaxgrasp as jg

n = int(sys.argv[1]) if len(sys.argv) > 1 else 1
jg.use_cpu_cores(n)
from jaxgrasp.sweep import load_spec  # noqa: E402
from jaxgrasp.sweep.execute import execute_chunk  # noqa: E402
from jaxgrasp.sweep.plan import make_plan  # noqa: E402
from jaxgrasp.sweep.shapes import load_shapes  # noqa: E402

spec = load_spec("paper")
shapes = load_shapes(spec.shapes, spec.source)
task = make_plan(spec, shapes).tasks[0]
for k in range(2):
    t0 = time.perf_counter()
    r = execute_chunk(task, shapes)
    print(n, k, round(time.perf_counter() - t0, 1), r.stats["solve_seconds"], r.stats["generations"], flush=True)
