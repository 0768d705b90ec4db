"""The coordinator at job sizes of 1k..160k robots, physics replaced by the stand-in rollout.

For each size: a fresh home, a real coordinator subprocess (bench/scale_coordinator.py:
uvicorn, local Ray with 2 CPUs, SQLite), one generate job POSTed, then until it ends a
client that GETs the job and lists jobs every POLL_S (timed) and reads the coordinator's
RSS. The per-tick costs come from the coordinator's own tick log.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
from morphid.schemas.jobs import JobState

from bench.latency import percentiles_ms
from bench.memory import rss_bytes
from tests.server import Server

REPO = Path(__file__).resolve().parents[1]
POLL_S = 0.25  # a client polling its job (GET job, list jobs) this often while it runs
READY_TIMEOUT_S = 180
SHARD_SIZE = 25  # robots per shard: the CLI's and the API's default


@dataclass
class JobFigures:
    robots: int
    shards: int
    finished: str  # the job's end state, or "cut at N s" when the bench stopped it
    submit_ms: float
    plan_s: float
    job_s: float
    commit_s: float
    tick_cpu_ms: dict[str, float]  # median thread CPU of ticks, by fifth of the job's shards
    statements: dict[str, float]  # median per tick, same fifths
    rows: dict[str, float]
    vm_kilosteps: dict[str, float]
    rss_mb: float  # the coordinator process at its peak (Ray's processes not included)
    db_mb: float
    get_ms: tuple[float, float]  # p50, p99
    list_ms: tuple[float, float]
    dataset_mb: float = 0.0
    ticks: int = 0
    notes: list[str] = field(default_factory=list)


def _start(home: Path, log: Path, robots: int) -> Server:
    server = Server(
        home,
        MORPHID_MAX_ROBOTS_PER_JOB=str(max(robots, 100_000)),
        PYTHONPATH=f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
    )  # Ray workers import bench.standin
    return server.start(
        READY_TIMEOUT_S,
        [
            sys.executable,
            str(REPO / "bench" / "scale_coordinator.py"),
            "--home",
            str(home),
            "--port",
            str(server.port),
            "--log",
            str(log),
        ],
    )


def _fifths(ticks: list[dict], shards: int, key: str, scale: float = 1.0) -> dict[str, float]:
    """Median of `key` over the ticks that ended in each fifth of the job (by shards done)."""
    out = {}
    for k in range(5):
        low, high = shards * k / 5, shards * (k + 1) / 5
        values = [
            t[key] * scale for t in ticks if low <= t["shards_done"] < high or (k == 4 and t["shards_done"] == shards)
        ]
        out[f"{20 * k}-{20 * (k + 1)}%"] = statistics.median(values) if values else float("nan")
    return out


def run_job(robots: int, trials: int, workdir: Path, max_seconds: float) -> JobFigures:
    home = workdir / f"coordinator-{robots}"
    shutil.rmtree(home, ignore_errors=True)
    home.mkdir(parents=True)
    log = home / "ticks.jsonl"
    server = _start(home, log, robots)
    rss, gets, lists = 0, [], []
    try:
        with httpx.Client(base_url=server.url, timeout=60) as http:
            spec = {
                "kind": "generate",
                "robots": robots,
                "seed": 1,
                "shard_size": SHARD_SIZE,
                "babbling": {"trials": trials},
            }
            start = time.perf_counter()
            response = http.post("/v1/jobs", json=spec)
            submit_ms = (time.perf_counter() - start) * 1000
            response.raise_for_status()
            job_id = response.json()["id"]
            state, finished = "queued", None
            while finished is None:
                time.sleep(POLL_S)
                rss = max(rss, rss_bytes(server.process.pid))
                t = time.perf_counter()
                job = http.get(f"/v1/jobs/{job_id}").json()
                gets.append(time.perf_counter() - t)
                t = time.perf_counter()
                http.get("/v1/jobs", params={"limit": 50}).raise_for_status()
                lists.append(time.perf_counter() - t)
                state = job["state"]
                if JobState(state).finished:
                    finished = state
                elif time.perf_counter() - start > max_seconds:
                    http.post(f"/v1/jobs/{job_id}/cancel")
                    finished = f"cut at {max_seconds:.0f} s"
            job_s = time.perf_counter() - start
            result = job.get("result") or {}
    finally:
        server.stop()
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    ticks = [line for line in lines if "wall_s" in line]
    plan_s = next((line["plan_s"] for line in lines if "plan_s" in line), float("nan"))
    shards = -(-robots // SHARD_SIZE)
    db = sum(p.stat().st_size for p in home.glob("jobs.db*"))
    dataset = home / "datasets"
    dataset_bytes = sum(p.stat().st_size for p in dataset.rglob("*") if p.is_file()) if dataset.exists() else 0
    figures = JobFigures(
        robots=robots,
        shards=shards,
        finished=finished,
        submit_ms=submit_ms,
        plan_s=plan_s,
        job_s=job_s,
        commit_s=next((line["commit_s"] for line in lines if "commit_s" in line), float("nan")),
        tick_cpu_ms=_fifths(ticks, shards, "cpu_s", 1000),
        statements=_fifths(ticks, shards, "statements"),
        rows=_fifths(ticks, shards, "rows"),
        vm_kilosteps=_fifths(ticks, shards, "vm_kilosteps"),
        rss_mb=rss / 2**20,
        db_mb=db / 2**20,
        get_ms=percentiles_ms(gets),
        list_ms=percentiles_ms(lists),
        dataset_mb=dataset_bytes / 2**20,
        ticks=len(ticks),
    )
    if result:
        figures.notes.append(f"dataset {result.get('robots')} robots, {result.get('trials')} trials")
    shutil.rmtree(dataset, ignore_errors=True)  # the bytes are counted; keep the disk free
    return figures
