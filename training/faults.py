"""An injected failure, for the tests of retries and resumption (off unless asked for).

With ``INTERMITTENT_MAS_FAULTS=FOLDER`` in a worker's environment, a task whose key (``/``
and ``:`` read as ``_``) names a file in FOLDER holding ``raise N`` raises
:class:`InjectedFault`, or with ``exit N`` ends its process at once (a crashed worker), the
next N times it starts; each start counts the file down.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ENV", "InjectedFault", "fault_file", "inject"]

ENV = "INTERMITTENT_MAS_FAULTS"


class InjectedFault(RuntimeError):
    """The failure a test asked for."""


def fault_file(folder: str | os.PathLike, key: str) -> Path:
    """The file that arms failures of task ``key``."""
    return Path(folder) / key.replace("/", "_").replace(":", "_")


def inject(key: str) -> None:
    """Fail as armed for ``key`` (see the module docstring), else return."""
    folder = os.environ.get(ENV)
    if not folder:
        return
    path = fault_file(folder, key)
    try:
        kind, count = path.read_text().split()
    except (FileNotFoundError, ValueError):
        return
    if int(count) <= 0:
        return
    path.write_text(f"{kind} {int(count) - 1}")
    if kind == "exit":
        os._exit(1)
    raise InjectedFault(f"injected failure of task {key}")
