"""One BLAS thread per process, set on import of rodocp."""

import os

import numpy  # noqa: F401  (BLAS must be loaded for the limit to apply to it)
import scipy.linalg  # noqa: F401
from threadpoolctl import threadpool_limits

# rodocp's dense matrices are small (Newton on 10²-sized systems): multi-threaded BLAS only
# contends. Measured on 2 busy cores, a 78 × 78 LU solve took 10 ms with OpenBLAS's default
# threads and 0.5 ms with one; collecting with 2 worker processes ran at 0.75× the speed of one
# worker with threaded BLAS, at 1.65× without. RODOCP_BLAS_THREADS overrides (0: leave BLAS
# alone).
THREADS = int(os.environ.get("RODOCP_BLAS_THREADS", "1"))
if THREADS > 0:
    threadpool_limits(THREADS, user_api="blas")
