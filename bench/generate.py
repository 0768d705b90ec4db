"""Generation throughput: bare physics loop vs the Ray pipeline on the same robots.

    .venv/bin/python bench/generate.py [--robots 24] [--shard-size 3] [--workers 2] [--rounds 1]

The bare loop runs the same sampling and babbling code, shard by shard, in plain worker
processes (a process pool: no Ray, no writing, no progress). Run with W processes it is
the ideal on W cores: what the machine's cores give when nothing but physics runs. The
pipeline runs the job through run_generation (sample -> rollout tasks, Parquet shards,
commit) with 1 and W shards in flight on one local Ray with W CPUs. W times the
one-process rate is printed too: the ideal of a machine whose cores scale perfectly.
Each round runs every pair that is compared back to back, because the same work drifts by
~10% over minutes on a shared machine; rates are over the summed times of all rounds.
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
        recording = babble_robot(
            _session.load(result.code),
            result.posture,
            spec.babbling,
            spec.seed,
            (plan.index, draw),
            code=result.code,
            robot_index=plan.first_robot + kept,
        )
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


def pipeline(spec: GenerateSpec, workers: int, in_flight: int, root: Path) -> tuple[float, int]:
    """(seconds, bytes written) for run_generation on a fresh local Ray with `workers` CPUs."""
    ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    ray.get([ray.remote(lambda: None).remote() for _ in range(workers)])  # workers up
    start = time.perf_counter()
    info = run_generation(spec, str(root), root.name, max_in_flight=in_flight)
    elapsed = time.perf_counter() - start
    ray.shutdown()
    return elapsed, sum(s.bytes for s in info.shards)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--robots", type=int, default=24)
    parser.add_argument("--shard-size", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=1, help="each round: bare 1, pipeline 1, bare W, pipeline W")
    args = parser.parse_args()
    if args.rounds < 1 or args.workers < 1:
        parser.error("--rounds and --workers must be at least 1")
    spec, w = GenerateSpec(robots=args.robots, seed=args.seed, shard_size=args.shard_size), args.workers

    seconds = {"bare 1": 0.0, "pipeline 1": 0.0, f"bare {w}": 0.0, f"pipeline {w}": 0.0}
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(args.rounds):  # each pair compared runs back to back: the machine drifts
            seconds["bare 1"] += bare_loop(spec, 1)
            seconds["pipeline 1"] += pipeline(spec, w, 1, Path(tmp) / f"one-{round_}")[0]
            seconds[f"bare {w}"] += bare_loop(spec, w)
            elapsed, size = pipeline(spec, w, w, Path(tmp) / f"many-{round_}")
            seconds[f"pipeline {w}"] += elapsed
    robots = args.robots * args.rounds
    bare_one, one, bare_many, many = (robots / s for s in seconds.values())
    bare_one_s, one_s, bare_many_s, many_s = seconds.values()
    print(
        f"robots: {args.robots} ({args.shard_size} per shard) x {args.rounds} rounds, "
        f"trials x steps: {spec.babbling.trials} x {spec.babbling.steps}"
    )
    print(f"bare loop, 1 process:          {bare_one:.3f} robots/s ({bare_one_s:.1f} s)")
    print(
        f"bare loop, {w} processes:        {bare_many:.3f} robots/s ({bare_many_s:.1f} s), {bare_many / bare_one:.2f}x"
    )
    print(
        f"pipeline, 1 worker:            {one:.3f} robots/s ({one_s:.1f} s), {one / bare_one:.3f} of ideal (bare, 1 process)"
    )
    print(
        f"pipeline, {w} workers:           {many:.3f} robots/s ({many_s:.1f} s), {many / bare_many:.3f} of ideal "
        f"(bare, {w} processes); {many / (w * bare_one):.3f} of {w} x bare, 1 process"
    )
    print(f"scaling 1 -> {w} workers:        {many / one:.2f}x")
    print(f"MB per 1,000 robots:           {size / args.robots * 1000 / 1e6:.1f}")


if __name__ == "__main__":
    main()
