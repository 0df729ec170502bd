"""Where numba keeps the compiled kernels (``cache=True``), set before any is defined.

numba caches a module's kernels in its ``__pycache__`` when the package folder is writable
(a source tree, an editable or a user install) and otherwise in its user-wide folder
(``~/.cache/numba``). Where neither is writable (a read-only site-packages of a service
account without a home) numba would refuse to define the kernels at import; then the cache
goes to ``$XDG_CACHE_HOME/intermittent-mas/numba`` or, failing that, a per-user folder under
the system's temporary directory. ``NUMBA_CACHE_DIR`` set by the user always wins.
"""

from __future__ import annotations

import logging
import os
import tempfile
from pathlib import Path

log = logging.getLogger(__name__)

__all__ = ["configure_numba_cache"]


def _writable(folder: Path) -> bool:
    """``folder`` exists and can be written, or can be made under a writable parent."""
    for parent in (folder, *folder.parents):
        if parent.exists():
            return parent.is_dir() and os.access(parent, os.W_OK | os.X_OK)
    return False


def configure_numba_cache(package: Path | None = None) -> Path | None:
    """The folder numba will cache this package's kernels in when it is not the default
    (``None``: the package's own ``__pycache__``, or ``NUMBA_CACHE_DIR``)."""
    import numba

    package = Path(__file__).resolve().parent if package is None else package
    if os.environ.get("NUMBA_CACHE_DIR") or _writable(package / "__pycache__"):
        return None
    user = os.getuid() if hasattr(os, "getuid") else os.environ.get("USERNAME", "user")
    candidates = [Path(tempfile.gettempdir()) / f"intermittent-mas-numba-{user}"]
    try:
        xdg = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        candidates.insert(0, xdg / "intermittent-mas" / "numba")
    except RuntimeError:  # no home folder to be found
        pass
    for folder in candidates:
        if _writable(folder):
            numba.config.CACHE_DIR = str(folder)  # type: ignore[attr-defined]
            log.debug("the package folder is read-only: numba caches in %s", folder)
            return folder
    log.warning("no writable folder for numba's cache (tried %s): numba cannot define the "
                "kernels; set NUMBA_CACHE_DIR", ", ".join(map(str, candidates)))
    return None
