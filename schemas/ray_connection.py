"""How every room joins Ray: the one call, shared because workers and trainer may not
import each other."""

from __future__ import annotations

import ray


def connect_ray(address: str | None = None, num_cpus: int | None = None) -> None:
    """Join `address` (or RAY_ADDRESS) if given, else start a local Ray with `num_cpus`
    (default: all); a no-op when this process is connected already."""
    if ray.is_initialized():
        return
    ray.init(
        address=address,
        num_cpus=None if address else num_cpus,
        include_dashboard=False,
        log_to_driver=False,
        configure_logging=False,
    )
