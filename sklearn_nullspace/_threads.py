"""One BLAS and OpenMP thread while the package computes.

Step 1 is non-convex: a last-bit difference in a matrix product (which
multi-threaded BLAS and OpenMP reductions give, depending on the thread
count) can move a fit to another local minimum. So every public fit,
predict, score and transform runs with one thread for BLAS and OpenMP, and
the results are the same bit for bit whatever the machine's core count, the
joblib backend or ``n_jobs``; parallelism comes from ``n_jobs`` instead
(independent LM runs side by side). The matrices of a step-1 iteration are
small (``d * n_features`` up to a few hundred), where BLAS threads only cost.

BLAS's limit is process-wide, so it is entered once and left by the last
caller, under a lock: concurrent fits in threads (joblib's threading
backend, ``GridSearchCV(n_jobs=...)`` with it) neither undo each other's
limit nor leave the process at one thread. OpenMP's (k-means) is per
thread, and each caller sets its own.
"""

import threading
from contextlib import contextmanager
from functools import wraps

from threadpoolctl import ThreadpoolController

_LOCK = threading.Lock()
# depth: callers inside; limiter: the active BLAS limit; controller: made once
# per process (scanning the loaded libraries takes milliseconds).
_STATE = {"depth": 0, "limiter": None, "controller": None}


def _controller():
    with _LOCK:
        if _STATE["controller"] is None:
            _STATE["controller"] = ThreadpoolController()
        return _STATE["controller"]


@contextmanager
def single_threaded():
    """Limit BLAS and OpenMP to one thread until the last caller leaves.

    BLAS's thread count is one setting of the process: it is set by the
    first caller and restored by the last. OpenMP's is a setting of each
    thread (``omp_set_num_threads``): each caller sets and restores its own.
    """
    controller = _controller()
    with _LOCK:
        if _STATE["depth"] == 0:
            _STATE["limiter"] = controller.limit(limits=1, user_api="blas")
        _STATE["depth"] += 1
    openmp = controller.select(user_api="openmp").limit(limits=1)
    try:
        yield
    finally:
        openmp.restore_original_limits()
        with _LOCK:
            _STATE["depth"] -= 1
            if _STATE["depth"] == 0:
                _STATE["limiter"].restore_original_limits()
                _STATE["limiter"] = None


def single_threaded_method(method):
    """Decorator: run ``method`` inside :func:`single_threaded`."""

    @wraps(method)
    def wrapper(*args, **kwargs):
        with single_threaded():
            return method(*args, **kwargs)

    return wrapper
