"""Cores a Ray worker claims (``jaxgrasp.core_claims``): processes of one machine that
claim cores get distinct ones, a claim lives as long as its process, and a claim that
cannot be met pins nothing. Each claim runs in a fresh interpreter (it pins the process)."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
                                reason="needs CPU affinity and at least two cores")

_CLAIM = textwrap.dedent("""
    import os, sys
    from pathlib import Path
    from jaxgrasp.core_claims import claim_cores
    got = claim_cores(int(sys.argv[1]), Path(sys.argv[2]))
    print(got, sorted(os.sched_getaffinity(0)), flush=True)
    sys.stdin.readline()  # hold the claim until told
""")


def _claim(count, folder):
    p = subprocess.Popen([sys.executable, "-c", _CLAIM, str(count), str(folder)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True)
    got, affinity = p.stdout.readline().strip().split("] ")
    return p, eval(got + "]"), eval(affinity)


def test_workers_of_one_machine_get_distinct_cores_while_they_live(tmp_path):
    cores = len(os.sched_getaffinity(0))
    first, a, aff_a = _claim(1, tmp_path)
    second, b, aff_b = _claim(1, tmp_path)
    try:
        assert len(a) == 1 and len(b) == 1 and a != b
        assert aff_a == a and aff_b == b  # each runs on its claim only
        if cores == 2:  # both cores held: a third claim pins nothing
            third, c, aff_c = _claim(1, tmp_path)
            third.communicate("\n")
            assert c == [] and len(aff_c) == cores
    finally:
        first.communicate("\n")
    again, d, _ = _claim(1, tmp_path)  # the first process ended: its core is free again
    again.communicate("\n")
    second.communicate("\n")
    assert d == a


def test_a_task_of_every_core_is_not_pinned(tmp_path):
    p, got, affinity = _claim(len(os.sched_getaffinity(0)), tmp_path)
    p.communicate("\n")
    assert got == [] and len(affinity) == len(os.sched_getaffinity(0))
