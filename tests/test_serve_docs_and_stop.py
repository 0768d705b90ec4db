"""A newcomer's coordinator: /docs offline, `jobs submit --wait` readable, a clean stop tidy.

One real server (uvicorn, local Ray, SQLite); the last test stops it.
"""

import contextlib
import json
import os
import re
import signal
import sqlite3
import subprocess

import httpx
import pytest

from tests.server import MORPHID, module_server  # noqa: F401 (the module's `server` fixture)

TINY = {"kind": "generate", "robots": 2, "seed": 7, "shard_size": 1, "babbling": {"trials": 1, "steps": 1}}


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_docs_pages_load_only_files_the_server_serves(server, page):
    html = httpx.get(f"{server.url}{page}").text
    assets = re.findall(r'(?:src|href)="([^"]+)"', html)
    assert any(a.endswith(".js") for a in assets), html
    assert all(a.startswith("/") for a in assets), assets  # no CDN: nothing outside this server
    for asset in [*assets, "/openapi.json"]:
        response = httpx.get(f"{server.url}{asset}")
        assert response.status_code == 200 and len(response.content) > 100, asset
    assert "/openapi.json" in html


def _jobs(server, *args):
    done = subprocess.run([MORPHID, "jobs", "--server", server.url, *args], capture_output=True, timeout=300)
    return done.returncode, done.stdout.decode(), done.stderr  # stderr as bytes: text mode would turn "\r" into "\n"


def test_submit_wait_prints_a_summary_and_json_on_request(server):
    code, out, err = _jobs(server, "submit", json.dumps(TINY), "--wait")
    assert code == 0, err
    lines = out.splitlines()
    assert re.fullmatch(r"job [0-9a-f-]{36} \(generate\) succeeded after \d+ (min \d+ )?s", lines[0]), lines
    assert re.search(r"dataset generate-[0-9a-f]{8}: 2 robots, 2 trials", out) and len(lines) <= 4
    assert b"\r" not in err and b"generate: 2/2 robots (100%)" in err  # stderr is a pipe: plain lines
    job_id = lines[0].split()[1]
    view = json.loads(_jobs(server, "show", job_id, "--json")[1])
    assert view["state"] == "succeeded" and view["result"]["robots"] == 2


def test_a_clean_stop_folds_the_wal_into_the_database(server):
    """Ctrl+C (SIGINT to the process group, as a terminal sends it): jobs.db alone remains."""
    wal = server.home / "jobs.db-wal"
    assert wal.exists()  # SQLite in WAL mode while the server runs
    os.killpg(server.process.pid, signal.SIGINT)
    try:
        assert server.process.wait(timeout=120) == 0
    finally:
        with contextlib.suppress(ProcessLookupError):  # whatever of its local Ray is left
            os.killpg(server.process.pid, signal.SIGKILL)
    assert not wal.exists() and not (server.home / "jobs.db-shm").exists()
    with sqlite3.connect(server.home / "jobs.db") as db:
        assert db.execute("SELECT state FROM jobs").fetchall() == [("succeeded",)]
