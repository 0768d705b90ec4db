"""Bursts of identify requests against a real coordinator, and the page's first load.

    .venv/bin/python bench/identify_load.py [--burst 24] [--big-burst 200] [--jobs 1000]

A fresh home: a real `morphid serve` with a token (local Ray of 2 CPUs, so identify's
bound is 2 running and 8 waiting) generates one robot with one trial of the default
10 x 10 protocol, the README's way of making a real recording, which every request then
sends as JSON. During each burst (all requests at once, aiohttp) it samples every 0.2 s
the server's process tree (its RSS and its Ray workers running identify) and asks
/healthz every 50 ms; a tiny generate job submitted beside the first burst shows whether
jobs still get their turn. Each request counts as served (200) or refused (503 with a
Retry-After); anything else is lost. Last, `--jobs` generate jobs are queued and
cancelled (the page's queue is then that long) and Debian's chromium times the page's
first load, fresh each time, until the queue's first page is drawn.
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing
import multiprocessing.connection
import multiprocessing.synchronize
import os
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import aiohttp
import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from morphid.services.client import Client

from bench.latency import percentiles_ms
from tests.server import Server

TOKEN = "bench-token"
TINY_JOB = {"kind": "generate", "robots": 2, "seed": 5, "shard_size": 1, "babbling": {"trials": 1, "steps": 1}}
PAGE_LOADS = 5
IDENTIFY_TITLE = "ray::identify_trials"  # what Ray names a worker process while it runs the task


def process_tree(root: int) -> list[int]:
    """`root` and every process below it (the coordinator, its local Ray, Ray's workers)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                ppid = int(Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    tree, todo = [], [root]
    while todo:
        pid = todo.pop()
        tree.append(pid)
        todo += children.get(pid, [])
    return tree


def tree_sample(root: int) -> tuple[float, int]:
    """(RSS in GB of the tree, processes running identify)."""
    rss_kb, identifying = 0, 0
    for pid in process_tree(root):
        try:
            status = Path(f"/proc/{pid}/status").read_text()
            title = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
        except OSError:
            continue
        rss_kb += next((int(line.split()[1]) for line in status.splitlines() if line.startswith("VmRSS:")), 0)
        identifying += title.startswith(IDENTIFY_TITLE)
    return rss_kb / 1e6, identifying


def probe_health(url: str, stop: multiprocessing.synchronize.Event, out: multiprocessing.connection.Connection) -> None:
    """/healthz every 50 ms until `stop`, in a process of its own: the burst's client and
    the tree sampler hold this process's GIL, which would count as the server's latency."""
    latencies = []
    with httpx.Client(base_url=url, timeout=10) as client:
        while not stop.wait(0.05):
            started = time.perf_counter()
            assert client.get("/healthz").status_code == 200
            latencies.append(time.perf_counter() - started)
    out.send(latencies)


class Watch:
    """Samples the tree on a thread and /healthz in a process while a burst runs."""

    def __init__(self, server: Server) -> None:
        self.server, self.stop = server, threading.Event()
        self.rss: list[float] = []
        self.identifying: list[int] = []
        self.health: list[float] = []

    def __enter__(self) -> Watch:
        self.health_stop = multiprocessing.Event()
        self.health_in, health_out = multiprocessing.Pipe(duplex=False)
        self.prober = multiprocessing.Process(target=probe_health, args=(self.server.url, self.health_stop, health_out))
        self.prober.start()
        self.sampler = threading.Thread(target=self._tree)
        self.sampler.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.health_stop.set()
        self.health = self.health_in.recv()
        self.prober.join()
        self.sampler.join()

    def _tree(self) -> None:
        while not self.stop.wait(0.2):
            rss, identifying = tree_sample(self.server.process.pid)
            self.rss.append(rss)
            self.identifying.append(identifying)


async def burst(url: str, body: bytes, count: int) -> list[tuple[int, float, str | None]]:
    """(status, seconds, Retry-After) of `count` identify requests sent at once."""
    headers = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
    connector = aiohttp.TCPConnector(limit=0)
    async with aiohttp.ClientSession(connector=connector, timeout=aiohttp.ClientTimeout(total=600)) as session:

        async def one() -> tuple[int, float, str | None]:
            started = time.perf_counter()
            async with session.post(f"{url}/v1/identify", data=body, headers=headers) as response:
                await response.read()
                return response.status, time.perf_counter() - started, response.headers.get("Retry-After")

        return await asyncio.gather(*(one() for _ in range(count)))


def measure_burst(server: Server, client: Client, body: bytes, count: int, idle_gb: float, with_job: bool) -> None:
    with Watch(server) as watch:
        job = client.submit({**TINY_JOB, "seed": 100 + count}) if with_job else None
        started = time.perf_counter()
        answers = asyncio.run(burst(server.url, body, count))
        wall = time.perf_counter() - started
        job_s = _job_seconds(client, job) if job else None
    served = [s for status, s, _ in answers if status == 200]
    refused = [r for status, _, r in answers if status == 503]
    lost = count - len(served) - len(refused) + sum(1 for r in refused if not (r or "").isdigit())
    health_p50, health_p99 = percentiles_ms(watch.health)
    print(f"\n{count} identify requests at once ({wall:.1f} s wall):")
    print(f"  served {len(served)}, refused 503 with Retry-After {len(refused)}, lost {lost}")
    print(f"  latency p50 all {statistics.median(s for _, s, _ in answers):.2f} s", end="")
    if served:
        print(f", served p50 {statistics.median(served):.2f} s, max {max(served):.2f} s", end="")
    print(f"\n  workers running identify at once: max {max(watch.identifying, default=0)}")
    print(f"  /healthz p50 {health_p50:.1f} ms, p99 {health_p99:.1f} ms over {len(watch.health)} requests")
    print(f"  server tree RSS: idle {idle_gb:.2f} GB, peak {max(watch.rss):.2f} GB (+{max(watch.rss) - idle_gb:.2f})")
    if job_s is not None:
        print(f"  a tiny generate job submitted beside it: succeeded after {job_s:.1f} s")


def _job_seconds(client: Client, job: dict) -> float:
    final = client.wait(job["id"], timeout_s=600, poll_s=0.2)
    assert final["state"] == "succeeded", final
    return _parse(final["finished_at"]) - _parse(final["created_at"])


def _parse(stamp: str) -> float:
    from datetime import datetime

    return datetime.fromisoformat(stamp).timestamp()


def fill_queue(client: Client, jobs: int) -> None:
    for k in range(jobs):
        job = client.submit({**TINY_JOB, "seed": 10_000 + k})
        client.post(f"/v1/jobs/{job['id']}/cancel", None)


def page_loads(url: str) -> list[float]:
    """Seconds from navigation to the queue's first page drawn, a fresh browser context each."""
    from playwright.sync_api import sync_playwright

    times = []
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path="/usr/bin/chromium", args=["--no-sandbox"])
        for _ in range(PAGE_LOADS):
            context = browser.new_context()
            page = context.new_page()
            started = time.perf_counter()
            page.goto(url + "/")
            page.wait_for_function("document.querySelectorAll('#jobs tr[data-job]').length === 20")
            times.append(time.perf_counter() - started)
            context.close()
        browser.close()
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--burst", type=int, default=24)
    parser.add_argument("--big-burst", type=int, default=200)
    parser.add_argument("--jobs", type=int, default=1000, help="queued and cancelled before the page is timed")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as home:
        server = Server(Path(home), MORPHID_API_TOKEN=TOKEN).start()
        try:
            client = Client(server.url, TOKEN)
            made = client.wait(
                client.submit({"kind": "generate", "robots": 1, "seed": 3, "babbling": {"trials": 1}})["id"]
            )
            dataset = made["result"]["dataset_id"]
            code = client.get(f"/v1/datasets/{dataset}/robots")["robots"][0]["code"]
            body = httpx.get(f"{server.url}/v1/datasets/{dataset}/robots/{code}/recording").content
            info = client.get("/v1/server")
            print(f"one recording of {code}: {len(body) / 1e3:.0f} kB JSON, 1 trial of 10 x 10 steps")
            print(f"identify bound: {info['identify_running']} running, {info['identify_waiting']} waiting")
            single = asyncio.run(burst(server.url, body, 1))[0]
            print(f"one request alone: {single[0]} in {single[1]:.2f} s")
            idle_gb, _ = tree_sample(server.process.pid)
            with Watch(server) as idle:
                time.sleep(5)
            print(
                "/healthz idle, the machine as it is: p50 {:.1f} ms, p99 {:.1f} ms".format(*percentiles_ms(idle.health))
            )
            measure_burst(server, client, body, args.burst, idle_gb, with_job=True)
            measure_burst(server, client, body, args.big_burst, idle_gb, with_job=False)
            started = time.perf_counter()
            fill_queue(client, args.jobs)
            print(f"\n{args.jobs} jobs queued and cancelled in {time.perf_counter() - started:.1f} s")
            loads = page_loads(server.url)
            print(
                f"page first load (20 jobs of {args.jobs + 3} drawn): "
                + ", ".join(f"{t * 1000:.0f}" for t in loads)
                + " ms"
            )
        finally:
            server.stop()


if __name__ == "__main__":
    main()
