"""PyBullet, imported so that its C banners stay off our stdout (which may carry JSON lines)
and stderr (where a user's errors and progress go)."""

from __future__ import annotations

import contextlib
import ctypes
import os
from collections.abc import Iterator


@contextlib.contextmanager
def quiet_stdout(fds: tuple[int, ...] = (1,)) -> Iterator[None]:
    """Point the file descriptors (default: stdout) at /dev/null while PyBullet's C code
    prints its banners."""
    saved = [os.dup(fd) for fd in fds]
    with open(os.devnull, "w") as devnull:
        for fd in fds:
            os.dup2(devnull.fileno(), fd)
    try:
        yield
    finally:
        ctypes.CDLL(None).fflush(None)  # C stdio buffers would otherwise flush at exit
        for fd, copy in zip(fds, saved):
            os.dup2(copy, fd)
            os.close(copy)


with quiet_stdout((1, 2)):  # the build-time banner goes to stderr
    import pybullet
    import pybullet_data
    from pybullet_utils.bullet_client import BulletClient

__all__ = ["BulletClient", "pybullet", "pybullet_data", "quiet_stdout"]
