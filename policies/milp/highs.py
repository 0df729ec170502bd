"""HiGHS instances that keep stdout clean, and runs that survive another solver's threads.

HiGHS prints its banner on the C++ standard output the first time a ``Highs`` is made in a
process, before any option can silence it; commands whose stdout is JSON (``reproduce``,
``evaluate``) must not carry it. The banner goes to stderr instead.

Our models run with ``threads = 1``. HiGHS keeps one task scheduler per thread of the
process, made at the first run with that run's thread count; a later run asking another
count is refused (status ``kError``, model status ``Not Set``) and nothing is solved. Any
HiGHS solve made before ours in the same thread with the default count (cvxpy's
``solver=cp.HIGHS``, say) did that: every LP of the schedule search then failed and was
dropped. :func:`run_highs` re-makes the scheduler and runs again when that happens.
"""

from __future__ import annotations

import os
import sys
import threading

__all__ = ["quiet_highs", "run_highs"]

_lock = threading.Lock()


def quiet_highs():
    """A ``highspy.Highs`` with ``output_flag`` off; its banner, if any, went to stderr."""
    import highspy

    with _lock:
        sys.stdout.flush()
        saved = os.dup(1)
        try:
            os.dup2(2, 1)
            h = highspy.Highs()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
    h.setOptionValue("output_flag", False)
    return h


def run_highs(h):
    """``h.run()``; if HiGHS refused to run because this thread's task scheduler was made
    with another thread count, the scheduler is made again and the run repeated. Returns the
    run's ``HighsStatus``."""
    import highspy

    status = h.run()
    if status == highspy.HighsStatus.kError \
            and h.getModelStatus() == highspy.HighsModelStatus.kNotset:
        threads = h.getOptionValue("threads")
        threads = threads[1] if isinstance(threads, tuple) else threads
        if threads and highspy.Highs.getThreadSchedulerNumThreads() != threads:
            reset = getattr(highspy.Highs, "resetThreadScheduler", None) \
                or highspy.Highs.resetGlobalScheduler  # highspy < 1.10
            reset(True)
            status = h.run()
    return status
