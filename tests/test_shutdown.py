"""SIGTERM (what Docker, Kubernetes and systemd send) stops a real `morphid serve` as
Ctrl+C does: it drains, exits 0, prints no traceback, and the local Ray it started goes
with it."""

import os
import signal
import time
from pathlib import Path

import httpx

from tests.server import Server


def _descendants(pid: int) -> set[int]:
    """Every process below `pid`, from /proc (each stat's fourth field is its parent)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # it ended while we looked
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    found, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            found.add(child)
            todo.append(child)
    return found


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(pid)
    return alive


def test_sigterm_drains_and_exits_cleanly_with_its_ray(tmp_path):
    server = Server(tmp_path / "home").start()
    try:
        job = httpx.post(
            f"{server.url}/v1/jobs",
            json={"kind": "generate", "robots": 6, "seed": 2, "shard_size": 1, "babbling": {"trials": 2, "steps": 2}},
        ).json()
        deadline = time.monotonic() + 120
        while (
            httpx.get(f"{server.url}/v1/jobs/{job['id']}").json()["state"] != "running" and time.monotonic() < deadline
        ):
            time.sleep(0.2)
        time.sleep(1)  # shards in flight: the dispatcher is busy with Ray
        ray_processes = _descendants(server.process.pid)
        assert ray_processes, "the server started no local Ray"

        os.kill(server.process.pid, signal.SIGTERM)
        assert server.process.wait(timeout=60) == 0
        log = (tmp_path / "home" / f"server-{server.port}.log").read_text()
        for sign in ("Traceback", "SIGTERM received", "dispatcher tick failed", "CancelledError"):
            assert sign not in log, log[-3000:]
        assert "Application shutdown complete" in log
        deadline = time.monotonic() + 15
        while _alive(ray_processes) and time.monotonic() < deadline:
            time.sleep(0.5)
        assert not _alive(ray_processes), f"still running after the server: {_alive(ray_processes)}"
    finally:
        server.stop()  # only if the SIGTERM did not stop it
