"""The coordinator against the library on the same job, and API latency under pollers.

    .venv/bin/python bench/service.py [--robots 12] [--shard-size 2] [--pollers 50]

1. run_generation in this process (local Ray, 2 CPUs) on the job;
2. the same job through a real `morphid serve` (its own local Ray, 2 CPUs), timed from
   POST to the job's success as seen by a client polling every 0.5 s;
   1 and 2 alternate for --rounds rounds, because the same job's time drifts by +-10%
   between runs on a shared 2-core machine; the ratio is of the summed times;
3. p50/p99 of GET /v1/jobs/{id} with 50 concurrent pollers (each its own connection),
   idle and while a job keeps every CPU busy with physics.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import time
from pathlib import Path

import httpx
import ray

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from morphid.schemas.generation import GenerateSpec, plan_shards
from morphid.services.client import Client
from morphid.workers.generate import run_generation
from morphid.workers.tasks import sample_task

from bench.latency import percentiles_ms
from tests.server import Server

WARM_UP = GenerateSpec(robots=2, shard_size=1, seed=9)  # sampled on both sides first: workers up, physics loaded


def library(spec: GenerateSpec, root: Path) -> float:
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    ray.get([sample_task.remote(plan, WARM_UP.seed) for plan in plan_shards(WARM_UP)])
    start = time.perf_counter()
    run_generation(spec, str(root), "library")
    elapsed = time.perf_counter() - start
    ray.shutdown()
    return elapsed


def through_service(client: Client, job_spec: dict) -> tuple[float, str]:
    """(seconds from POST to success seen by polling, job id), after a warm-up job."""
    warm_up = {"kind": "sample", "robots": WARM_UP.robots, "shard_size": WARM_UP.shard_size, "seed": WARM_UP.seed}
    client.wait(client.submit(warm_up)["id"], poll_s=0.5)
    start = time.perf_counter()
    job_id = client.submit(job_spec)["id"]
    client.wait(job_id, poll_s=0.5)
    return time.perf_counter() - start, job_id


async def _poll(http: httpx.AsyncClient, job_id: str, requests: int) -> list[float]:
    latencies = []
    for _ in range(requests):
        start = time.perf_counter()
        response = await http.get(f"/v1/jobs/{job_id}")
        latencies.append(time.perf_counter() - start)
        response.raise_for_status()
    return latencies


async def pollers(url: str, job_id: str, count: int, requests: int) -> tuple[list[float], list[float]]:
    """(first request of each poller, its TCP connect included; every later poll), sorted.

    The clients are made before any request: making one builds an SSL context (~30 ms of
    the load generator's CPU), which would otherwise be counted as the server's latency.
    """
    clients = [httpx.AsyncClient(base_url=url, timeout=30) for _ in range(count)]
    try:
        results = await asyncio.gather(*(_poll(http, job_id, requests) for http in clients))
    finally:
        await asyncio.gather(*(http.aclose() for http in clients))
    return sorted(r[0] for r in results), sorted(x for r in results for x in r[1:])


def poll_latencies(url: str, client: Client, done_job: str, busy_spec: dict, count: int, requests: int):
    """Pollers on a finished job (idle server), then on a job that keeps every CPU busy."""
    idle = asyncio.run(pollers(url, done_job, count, requests))
    busy = client.submit(busy_spec)["id"]
    time.sleep(5)  # let its shards occupy every CPU
    loaded = asyncio.run(pollers(url, busy, count, requests))
    client.cancel(busy)
    return idle, loaded


def _quantiles(latencies: list[float]) -> str:
    p50, p99 = percentiles_ms(latencies)
    return f"p50 {p50:.1f} ms, p99 {p99:.1f} ms"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--robots", type=int, default=12)
    parser.add_argument("--shard-size", type=int, default=2)
    parser.add_argument("--pollers", type=int, default=50)
    parser.add_argument("--requests", type=int, default=40, help="per poller, the first opens its connection")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    spec = GenerateSpec(robots=args.robots, seed=4, shard_size=args.shard_size)

    job_spec = {"kind": "generate", **spec.model_dump(mode="json")}
    library_s = service_s = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(args.rounds):
            library_s += library(spec, Path(tmp) / f"library-{round_}")
            server = Server(Path(tmp) / f"home-{round_}").start()
            client = Client(server.url)
            try:
                seconds, done = through_service(client, job_spec)
                service_s += seconds
                if round_ == args.rounds - 1:
                    idle, loaded = poll_latencies(
                        server.url, client, done, {**job_spec, "seed": 5}, args.pollers, args.requests
                    )
            finally:
                server.stop()
    robots = args.robots * args.rounds
    print(
        f"job: {args.robots} robots, {args.shard_size} per shard, {spec.babbling.trials} x {spec.babbling.steps} babbling, 2 CPUs"
    )
    print(f"library run_generation:  {robots / library_s:.3f} robots/s ({library_s:.1f} s in {args.rounds} rounds)")
    print(
        f"through the service:     {robots / service_s:.3f} robots/s ({service_s:.1f} s), {library_s / service_s:.3f} of the library"
    )
    for label, (first, polls) in (("no job running", idle), ("a job on every CPU", loaded)):
        print(
            f"GET /v1/jobs/{{id}}, {args.pollers} pollers, {label}: first request (connect) {_quantiles(first)}; "
            f"next {args.requests - 1} each {_quantiles(polls)}"
        )


if __name__ == "__main__":
    main()
