"""`policies.process_setup`: freed blocks stay in the process, so the next decision's temporaries
do not fault their pages in again; a user's own malloc settings win."""

from __future__ import annotations

import os
import subprocess
import sys

ROUNDS = """
import resource, sys
import numpy as np
from policies.process_setup import keep_freed_memory
kept = keep_freed_memory() if sys.argv[1] == "keep" else None
faults = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_minflt
np.ones(3 << 17)
before = faults()
for _ in range(30):  # a decision's 3 MB temporaries, with other work freed around them
    a = np.ones(3 << 17); b = np.ones(1 << 16); del a; c = np.ones(3 << 17); del b, c
print(kept, faults() - before)
"""


def faults_over_rounds(mode: str, env: dict[str, str] | None = None) -> tuple[str, int]:
    out = subprocess.run([sys.executable, "-c", ROUNDS, mode], capture_output=True, text=True,
                         check=True, env={**os.environ, **(env or {})}).stdout.split()
    return out[0], int(out[1])


def test_kept_memory_is_not_faulted_in_again_round_after_round() -> None:
    kept, fewer = faults_over_rounds("keep")
    _, default = faults_over_rounds("default")
    assert kept == "True"
    assert fewer * 3 < default, (fewer, default)  # measured 128 against 884


def test_a_user_who_tuned_malloc_keeps_their_settings() -> None:
    kept, faults = faults_over_rounds("keep", {"MALLOC_ARENA_MAX": "2",
                                               "MALLOC_TRIM_THRESHOLD_": "131072"})
    assert kept == "False"
    assert faults > 300


def test_a_deciding_process_runs_numpy_on_one_blas_thread() -> None:
    """Set up as the CLI sets itself up, the process's OpenBLAS pool is one thread (it
    starts with one per core), so a decision's products do not wait on other cores."""
    probe = ("import numpy, threadpoolctl\n"
             "from policies.process_setup import for_decisions\n"
             "before = [i['num_threads'] for i in threadpoolctl.threadpool_info()"
             " if i['user_api'] == 'blas']\n"
             "for_decisions()\n"
             "after = [i['num_threads'] for i in threadpoolctl.threadpool_info()"
             " if i['user_api'] == 'blas']\n"
             "print(before, after)\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "2"}).stdout
    assert out.split() == ["[2]", "[1]"], out


def test_the_blas_limit_holds_when_numpy_is_first_imported_after_it() -> None:
    """The CLI sets itself up before its commands import numpy: the limit must still be in
    force once they do."""
    probe = ("from policies.process_setup import for_decisions\n"
             "for_decisions()\n"
             "import numpy, threadpoolctl\n"
             "print([i['num_threads'] for i in threadpoolctl.threadpool_info()"
             " if i['user_api'] == 'blas'])\n")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, env={**os.environ, "OPENBLAS_NUM_THREADS": "2"}).stdout
    assert out.split() == ["[1]"], out
