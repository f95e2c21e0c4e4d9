"""Limiting a process's threads after numba has started its pool leaves numba usable."""

from __future__ import annotations

import subprocess
import sys

SCRIPT = """
import numba, numpy as np
from numba import njit, prange

@njit(parallel=True)
def total(a):
    s = 0.0
    for i in prange(a.size):
        s += a[i]
    return s

total(np.ones(1000))  # the pool starts with numba's default size
from dvao.data.workers import set_worker_threads
set_worker_threads(1)

@njit
def twice(x):  # compiling re-reads numba's configuration
    return 2 * x

print(twice(21), numba.get_num_threads())
"""


def test_a_compilation_after_limiting_threads_in_process_still_works():
    env = {"PATH": "/usr/bin:/bin", "NUMBA_NUM_THREADS": "2"}
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["42", "1"]
