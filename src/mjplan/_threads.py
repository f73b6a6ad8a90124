"""One BLAS thread while mjplan computes, so that a result does not depend on the machine.

OpenBLAS splits a matrix product over its threads, and how it splits changes the rounding:
the same window solved with one BLAS thread and with two differs by 4e-9 after 17 mesh
iterations, and a run's files then differ between this process and a Dask worker (whose
BLAS runs on one thread). mjplan's parallelism is in processes (windows, batch jobs), and
its matrices are a few hundred wide: one thread costs nothing and makes every run
byte-identical wherever it runs.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Limit the loaded BLAS libraries to one thread inside the block.

    Also a decorator (``@one_blas_thread()``); the undecorated function is ``__wrapped__``.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield
