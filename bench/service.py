"""The coordinator against the library on the same job, and API latency under pollers.

    .venv/bin/python bench/service.py [--robots 12] [--shard-size 2] [--pollers 50]

1. run_generation in this process (local Ray, 2 CPUs) on the job;
2. the same job through a real `morphid serve` (its own local Ray, 2 CPUs), timed from
   POST to the job's success as seen by polling;
3. p50/p99 of GET /v1/jobs/{id} with 50 concurrent pollers, idle and while a job keeps
   every CPU busy with physics.
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx
import ray

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.server import Server  # noqa: E402

from morphid.schemas.generation import GenerateSpec  # noqa: E402
from morphid.services.client import Client  # noqa: E402
from morphid.workers.generate import run_generation  # noqa: E402


def library(spec: GenerateSpec, root: Path) -> float:
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    ray.get([ray.remote(lambda: None).remote() for _ in range(2)])
    start = time.perf_counter()
    run_generation(spec, str(root), "library")
    elapsed = time.perf_counter() - start
    ray.shutdown()
    return elapsed


async def _poll(url: str, job_id: str, requests: int) -> list[float]:
    latencies = []
    async with httpx.AsyncClient(base_url=url, timeout=30) as http:
        for _ in range(requests):
            start = time.perf_counter()
            response = await http.get(f"/v1/jobs/{job_id}")
            latencies.append(time.perf_counter() - start)
            response.raise_for_status()
    return latencies


async def pollers(url: str, job_id: str, count: int, requests: int) -> list[float]:
    results = await asyncio.gather(*(_poll(url, job_id, requests) for _ in range(count)))
    return sorted(x for r in results for x in r)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--robots", type=int, default=12)
    parser.add_argument("--shard-size", type=int, default=2)
    parser.add_argument("--pollers", type=int, default=50)
    parser.add_argument("--requests", type=int, default=20, help="per poller")
    args = parser.parse_args()
    spec = GenerateSpec(robots=args.robots, seed=4, shard_size=args.shard_size)

    with tempfile.TemporaryDirectory() as tmp:
        library_s = library(spec, Path(tmp) / "library")
        server = Server(Path(tmp) / "home").start()
        try:
            client = Client(server.url)
            start = time.perf_counter()
            job = client.submit({"kind": "generate", **spec.model_dump(mode="json")})
            client.wait(job["id"], poll_s=0.5)
            service_s = time.perf_counter() - start
            idle = asyncio.run(pollers(server.url, job["id"], args.pollers, args.requests))
            busy = client.submit({"kind": "generate", **spec.model_dump(mode="json"), "seed": 5})
            time.sleep(5)  # let its shards occupy every CPU
            loaded = asyncio.run(pollers(server.url, busy["id"], args.pollers, args.requests))
            client.cancel(busy["id"])
        finally:
            server.stop()
    print(f"job: {args.robots} robots, {args.shard_size} per shard, {spec.babbling.trials} x {spec.babbling.steps} babbling, 2 CPUs")
    print(f"library run_generation:  {args.robots / library_s:.3f} robots/s ({library_s:.1f} s)")
    print(f"through the service:     {args.robots / service_s:.3f} robots/s ({service_s:.1f} s), {library_s / service_s:.3f} of the library")
    for label, latencies in (("no job running", idle), ("a job on every CPU", loaded)):
        p50 = statistics.median(latencies)
        p99 = latencies[int(0.99 * (len(latencies) - 1))]
        print(f"GET /v1/jobs/{{id}}, {args.pollers} pollers x {args.requests}, {label}: p50 {p50 * 1000:.1f} ms, p99 {p99 * 1000:.1f} ms")


if __name__ == "__main__":
    main()
