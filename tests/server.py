"""A real coordinator in a subprocess (uvicorn on 127.0.0.1, its own local Ray or a cluster)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from morphid.services.demo import free_port

MORPHID = str(Path(sys.executable).parent / "morphid")


class Server:
    def __init__(self, home: Path, **env: str) -> None:
        self.home, self.port = home, free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {**os.environ, "MORPHID_RAY_NUM_CPUS": "2", **env}
        self.process: subprocess.Popen | None = None

    def start(self, timeout_s: float = 120, command: list[str] | None = None) -> Server:
        """`morphid serve` on this home and port, or `command` (which must bind them)."""
        home = self.home
        home.mkdir(parents=True, exist_ok=True)
        with open(home / f"server-{self.port}.log", "ab") as log:  # the child keeps its own copy
            self.process = subprocess.Popen(
                command or [MORPHID, "serve", "--home", str(home), "--port", str(self.port)],
                env=self.env,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"server exited {self.process.returncode}; see {log.name}")
            try:
                if httpx.get(f"{self.url}/readyz", timeout=2).status_code == 200:
                    return self
            except httpx.TransportError:
                pass
            time.sleep(0.5)
        raise TimeoutError(f"server not ready after {timeout_s} s; see {log.name}")

    def kill(self) -> None:
        """SIGKILL the server and everything it started (its local Ray too), like a crash."""
        os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait()

    def stop(self) -> None:
        """SIGTERM to the server alone, as Docker and Kubernetes send it: its shutdown takes
        its local Ray down. Sent to the whole group, Ray's own processes die under the
        server's feet and its shutdown waits out Ray's timeouts (12-38 s, where this takes
        3). Whatever is left in the group after it is killed."""
        if self.process is None:
            return
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(timeout=30)
        with contextlib.suppress(ProcessLookupError):
            self.kill()


@pytest.fixture(scope="module", name="server")
def module_server(tmp_path_factory):
    """One real coordinator for a test module: import it into the module to use it."""
    s = Server(tmp_path_factory.mktemp("home")).start()
    yield s
    s.stop()
