"""HiGHS instances that keep stdout clean.

HiGHS prints its banner on the C++ standard output the first time a ``Highs`` is made in a
process, before any option can silence it; commands whose stdout is JSON (``reproduce``,
``evaluate``) must not carry it. The banner goes to stderr instead.
"""

from __future__ import annotations

import os
import sys
import threading

__all__ = ["quiet_highs"]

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
