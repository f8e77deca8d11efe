"""One BLAS thread per planning process.

The planner's matrix products are small (a population's points against a few Shekel peaks), so
OpenBLAS's extra threads do no useful work: they spin, and on a machine with other work they
take its cores. Measured with separate-jade-plus on paper-120 at load average 4.7 on 2 cores:
0.094 s wall and 0.082 s CPU with OpenBLAS's default threads, 0.054 s and 0.038 s with one. BLAS
reads these variables once, when numpy loads it, so they must be set before numpy is imported
(the CLI does so first) or in the environment of a process about to start (workers).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

#: The variables OpenBLAS, OpenMP, MKL, numexpr and Accelerate read for their thread counts.
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                    "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


def prefer_single_threaded_blas() -> None:
    """One thread for every BLAS this process (or a child) loads later, unless the user's
    environment already chose a count."""
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Set the thread variables to 1 for the processes started inside the block."""
    saved = {k: os.environ.get(k) for k in THREAD_VARIABLES}
    os.environ.update({k: "1" for k in THREAD_VARIABLES})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
