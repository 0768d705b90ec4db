"""/healthz while robot pictures render, on a real `morphid serve` (its own local Ray, 2 CPUs).

    .venv/bin/python bench/renders.py [--renders 8] [--slots 2 8]

For each render-slot setting (MORPHID_RENDER_CONCURRENCY), a fresh server gets --renders
concurrent GET /v1/robots/{code}/image.png for distinct standing codes (each a posture
search, seconds of CPU), while one client polls /healthz every 0.1 s; the same poller runs
first for 5 s on the idle server. Prints the renders' statuses and wall time, and the
p50/p99/max of /healthz idle and during the renders, side by side.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench.latency import percentiles_ms
from tests.server import Server

CODES = [  # standing robots (morphid robot sample -n 9 --seed 3)
    "6_2_4_6_15_0_11_1_19_0_1_11_9_10_8_6",
    "6_2_3_6_11_10_11_2_13_2_1_10_9_10_9_6",
    "16_0_2_11_10_1_6_2_14_11_6_10_18_0_10_1",
    "11_0_9_6_15_6_0_2_19_6_0_10_13_0_3_6",
    "10_2_1_4_11_8_6_5_13_4_6_7_14_10_11_8",
    "15_6_9_0_7_8_10_6_8_4_2_6_19_6_3_0",
    "10_9_4_1_11_5_2_6_13_7_10_6_14_3_8_11",
    "16_5_4_1_10_10_6_11_14_2_6_1_18_7_8_11",
]
POLL_S = 0.1


async def _poll_health(http: httpx.AsyncClient, until: asyncio.Event | float) -> list[float]:
    latencies = []
    while not (until.is_set() if isinstance(until, asyncio.Event) else time.monotonic() > until):
        start = time.perf_counter()
        (await http.get("/healthz")).raise_for_status()
        latencies.append(time.perf_counter() - start)
        await asyncio.sleep(POLL_S)
    return latencies


async def _render_all(http: httpx.AsyncClient, codes: list[str], done: asyncio.Event) -> tuple[list[int], float]:
    start = time.perf_counter()
    responses = await asyncio.gather(*(http.get(f"/v1/robots/{code}/image.png") for code in codes))
    done.set()
    return [r.status_code for r in responses], time.perf_counter() - start


async def measure(url: str, renders: int) -> tuple[list[float], list[float], list[int], float]:
    async with (
        httpx.AsyncClient(base_url=url, timeout=600) as health,
        httpx.AsyncClient(base_url=url, timeout=600) as pictures,
    ):
        idle = await _poll_health(health, time.monotonic() + 5)
        done = asyncio.Event()
        loaded, (statuses, wall) = await asyncio.gather(
            _poll_health(health, done), _render_all(pictures, CODES[:renders], done)
        )
    return idle, loaded, statuses, wall


def _figures(latencies: list[float]) -> str:
    p50, p99 = percentiles_ms(latencies)
    return f"p50 {p50:.1f} ms, p99 {p99:.1f} ms, max {max(latencies) * 1000:.1f} ms ({len(latencies)} polls)"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--renders", type=int, default=8, choices=range(1, len(CODES) + 1))
    parser.add_argument(
        "--slots", type=int, nargs="+", default=[2, 8], help="MORPHID_RENDER_CONCURRENCY values, one server each"
    )
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for slots in args.slots:
            server = Server(Path(tmp) / f"home-{slots}", MORPHID_RENDER_CONCURRENCY=str(slots)).start()
            try:
                idle, loaded, statuses, wall = asyncio.run(measure(server.url, args.renders))
            finally:
                server.stop()
            counts = ", ".join(f"{statuses.count(s)} x {s}" for s in sorted(set(statuses)))
            print(f"{args.renders} concurrent renders, {slots} render slots: {counts} in {wall:.1f} s")
            print(f"  /healthz idle:            {_figures(idle)}")
            print(f"  /healthz during renders:  {_figures(loaded)}")


if __name__ == "__main__":
    main()
