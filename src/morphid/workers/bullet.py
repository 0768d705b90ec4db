"""PyBullet, imported so that its C banners stay off our stdout (which may carry JSON lines)."""

from __future__ import annotations

import contextlib
import ctypes
import os
from typing import Iterator


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Point fd 1 at /dev/null while PyBullet's C code prints its banners."""
    saved = os.dup(1)
    with open(os.devnull, "w") as devnull:
        os.dup2(devnull.fileno(), 1)
    try:
        yield
    finally:
        ctypes.CDLL(None).fflush(None)  # C stdio buffers would otherwise flush at exit
        os.dup2(saved, 1)
        os.close(saved)


with quiet_stdout():
    import pybullet
    import pybullet_data
    from pybullet_utils.bullet_client import BulletClient

__all__ = ["BulletClient", "pybullet", "pybullet_data", "quiet_stdout"]
