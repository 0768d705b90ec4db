"""Generation throughput: bare physics loop vs the Ray pipeline on the same robots.

    .venv/bin/python bench/generate.py [--robots 24] [--shard-size 3] [--workers 2]

The bare loop runs the same sampling and babbling code in one process with no Ray and no
writing; the ideal for W workers is W times its rate. The pipeline runs the job through
run_generation (sample -> rollout tasks, Parquet shards, commit) with 1 and W shards in
flight on one local Ray with W CPUs.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import ray

from morphid.schemas.generation import GenerateSpec, plan_shards
from morphid.workers.babbling import babble_robot
from morphid.workers.generate import run_generation
from morphid.workers.sampling import accepted_draws
from morphid.workers.sim import PhysicsSession


def bare_loop(spec: GenerateSpec) -> float:
    """Seconds to sample and babble every robot of the job in a plain loop."""
    import collections
    import itertools

    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp, PhysicsSession(tmp) as session:
        for plan in plan_shards(spec):
            draws = accepted_draws(session, spec.seed, collections.Counter(), plan.index)
            kept = 0
            for draw, result in itertools.islice(draws, plan.robots * 4):
                recording = babble_robot(session.load(result.code), result.posture, spec.babbling, spec.seed, (plan.index, draw))
                kept += not recording.dropped
                if kept == plan.robots:
                    break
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
    spec = GenerateSpec(robots=args.robots, seed=args.seed, shard_size=args.shard_size)

    bare_s = bare_loop(spec)
    ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
    ray.get([ray.remote(lambda: None).remote() for _ in range(args.workers)])  # workers up
    with tempfile.TemporaryDirectory() as tmp:
        one_s, _ = pipeline(spec, 1, Path(tmp) / "one")
        many_s, size = pipeline(spec, args.workers, Path(tmp) / "many")
    bare_rate, one_rate, many_rate = (args.robots / s for s in (bare_s, one_s, many_s))
    print(f"robots: {args.robots} ({args.shard_size} per shard), trials x steps: {spec.babbling.trials} x {spec.babbling.steps}")
    print(f"bare physics loop, 1 core:        {bare_rate:.3f} robots/s ({bare_s:.1f} s)")
    print(f"pipeline, 1 worker:               {one_rate:.3f} robots/s ({one_s:.1f} s), {one_rate / bare_rate:.3f} of ideal")
    print(f"pipeline, {args.workers} workers:              {many_rate:.3f} robots/s ({many_s:.1f} s), "
          f"{many_rate / (args.workers * bare_rate):.3f} of ideal ({args.workers} x bare)")
    print(f"scaling 1 -> {args.workers} workers:           {many_rate / one_rate:.2f}x")
    print(f"MB per 1,000 robots:              {size / args.robots * 1000 / 1e6:.1f}")


if __name__ == "__main__":
    main()
