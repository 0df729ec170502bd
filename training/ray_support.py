"""Ray, optional: a clear error without it, and one way to start or join an instance.

``--ray`` alone (the value ``"local"``) starts a Ray instance on this machine's cores;
``--ray ADDRESS`` joins a running cluster (``ray start --head`` prints the address).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

log = logging.getLogger(__name__)

__all__ = ["LOCAL", "RayUnavailable", "connect", "require_ray"]

LOCAL = "local"
"""The ``--ray`` value meaning: start a local instance."""


class RayUnavailable(ValueError):
    """Ray is needed but not installed (a usage error: the command line exits with 2)."""


def require_ray(feature: str = "--ray") -> ModuleType:
    """The ``ray`` module, or :class:`RayUnavailable` naming the extra to install."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report, no network
    try:
        import ray
    except ImportError:
        raise RayUnavailable(f"{feature} needs Ray: pip install 'intermittent-mas[ray]'") from None
    return ray


@contextmanager
def connect(address: str, num_cpus: int | None = None) -> Iterator[ModuleType]:
    """Ray, initialised for the block: an instance already initialised in this process is
    used as it is (and left running); ``LOCAL`` starts one with ``num_cpus`` (default: this
    machine's cores) and stops it afterwards; any other value is a cluster address to join."""
    ray = require_ray()
    if ray.is_initialized():
        yield ray
        return
    kwargs = {"include_dashboard": False, "log_to_driver": False, "ignore_reinit_error": True}
    if address == LOCAL:
        ray.init(num_cpus=num_cpus or os.cpu_count() or 1, **kwargs)
    else:
        ray.init(address=address, **kwargs)
    log.info("Ray: %s CPUs", ray.cluster_resources().get("CPU"))
    try:
        yield ray
    finally:
        ray.shutdown()
