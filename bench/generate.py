"""Generation throughput: bare physics loop vs the Ray pipeline on the same robots.

    .venv/bin/python bench/generate.py [--robots 24] [--shard-size 3] [--workers 2]

The bare loop runs the same sampling and babbling code, shard by shard, in plain worker
processes (a process pool: no Ray, no writing, no progress). Run with W processes it is
the ideal on W cores: what the machine's cores give when nothing but physics runs. The
pipeline runs the job through run_generation (sample -> rollout tasks, Parquet shards,
commit) with 1 and W shards in flight on one local Ray with W CPUs. W times the
one-process rate is printed too: the ideal of a machine whose cores scale perfectly.
"""

from __future__ import annotations

import argparse
import collections
import itertools
import multiprocessing
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import ray

from morphid.schemas.generation import GenerateSpec, ShardPlan, plan_shards
from morphid.workers.babbling import babble_robot
from morphid.workers.generate import run_generation
from morphid.workers.sampling import accepted_draws
from morphid.workers.sim import PhysicsSession

_session: PhysicsSession | None = None


def bare_shard(spec: GenerateSpec, plan: ShardPlan) -> None:
    """Sample and babble one shard's robots, keeping nothing (the rollout task's loop)."""
    global _session
    _session = _session or PhysicsSession()
    draws = accepted_draws(_session, spec.seed, collections.Counter(), plan.index)
    kept = 0
    for draw, result in itertools.islice(draws, plan.robots * 4):
        recording = babble_robot(_session.load(result.code), result.posture, spec.babbling, spec.seed, (plan.index, draw))
        kept += not recording.dropped
        if kept == plan.robots:
            return


def bare_loop(spec: GenerateSpec, processes: int) -> float:
    """Seconds for `processes` plain processes to work through every shard of the job."""
    plans = plan_shards(spec)
    with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn")) as pool:
        list(pool.map(time.sleep, [0.5] * processes))  # processes up, as Ray's workers are
        start = time.perf_counter()
        list(pool.map(bare_shard, [spec] * len(plans), plans))
        return time.perf_counter() - start


def pipeline(spec: GenerateSpec, in_flight: int, root: Path) -> tuple[float, int]:
    start = time.perf_counter()
    info = run_generation(spec, str(root), root.name, max_in_flight=in_flight)
    return time.perf_counter() - start, sum(s.bytes for s in info.shards)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--robots", type=int, default=24)
    parser.add_argument("--shard-size", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    spec, w = GenerateSpec(robots=args.robots, seed=args.seed, shard_size=args.shard_size), args.workers

    bare_one_s, bare_many_s = bare_loop(spec, 1), bare_loop(spec, w)
    ray.init(num_cpus=w, include_dashboard=False, log_to_driver=False)
    ray.get([ray.remote(lambda: None).remote() for _ in range(w)])  # workers up
    with tempfile.TemporaryDirectory() as tmp:
        one_s, _ = pipeline(spec, 1, Path(tmp) / "one")
        many_s, size = pipeline(spec, w, Path(tmp) / "many")
    bare_one, bare_many, one, many = (args.robots / s for s in (bare_one_s, bare_many_s, one_s, many_s))
    print(f"robots: {args.robots} ({args.shard_size} per shard), trials x steps: {spec.babbling.trials} x {spec.babbling.steps}")
    print(f"bare loop, 1 process:          {bare_one:.3f} robots/s ({bare_one_s:.1f} s)")
    print(f"bare loop, {w} processes:        {bare_many:.3f} robots/s ({bare_many_s:.1f} s), {bare_many / bare_one:.2f}x")
    print(f"pipeline, 1 worker:            {one:.3f} robots/s ({one_s:.1f} s), {one / bare_one:.3f} of ideal (bare, 1 process)")
    print(f"pipeline, {w} workers:           {many:.3f} robots/s ({many_s:.1f} s), {many / bare_many:.3f} of ideal "
          f"(bare, {w} processes); {many / (w * bare_one):.3f} of {w} x bare, 1 process")
    print(f"scaling 1 -> {w} workers:        {many / one:.2f}x")
    print(f"MB per 1,000 robots:           {size / args.robots * 1000 / 1e6:.1f}")


if __name__ == "__main__":
    main()
