"""Faults injected into Ray's worker processes by the tests, so production code carries no hooks.

A Ray task runs in another process, out of a test's monkeypatch's reach. `crashing_ray`
restarts the local Ray with a worker_process_setup_hook that, in every worker process it
starts, replaces one module-level function with a wrapper that kills the process
(os._exit, as a kill would) just before the first call that `fires` picks, the first time
only: a marker file remembers it across processes, so a retry or a rerun goes through.
The production function that calls it looks the name up in its module at each call, so
it calls the wrapper.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import ray
import ray.cloudpickle

LOCAL_RAY = {"num_cpus": 2, "include_dashboard": False, "log_to_driver": False}  # the tests' local Ray


def _kill_before(module: str, function: str, fires: Callable[..., bool], marker: Path) -> Callable[[], None]:
    def install() -> None:
        owner = importlib.import_module(module)
        real = getattr(owner, function)

        @functools.wraps(real)
        def dies_once(*args, **kwargs):
            if fires(*args, **kwargs) and not marker.exists():
                marker.touch()
                os._exit(1)
            return real(*args, **kwargs)

        setattr(owner, function, dies_once)

    return install


@contextlib.contextmanager
def crashing_ray(module: str, function: str, fires: Callable[..., bool], marker: Path) -> Iterator[None]:
    """A local Ray whose workers die once before the call of `module.function` that
    `fires(*args, **kwargs)` picks; the plain local Ray again afterwards."""
    # Workers cannot import the tests package: the hook travels by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    ray.shutdown()
    ray.init(**LOCAL_RAY, runtime_env={"worker_process_setup_hook": _kill_before(module, function, fires, marker)})
    try:
        yield
    finally:
        ray.shutdown()
        ray.init(**LOCAL_RAY)
