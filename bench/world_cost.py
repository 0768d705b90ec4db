"""Generation cost with randomised worlds against the fixed world: the same job side by side.

    .venv/bin/python bench/world_cost.py [--robots 12] [--trials 2] [--shard-size 4] [--rounds 2]

Both jobs (the same seed, robots and babbling) run in this one process through the
generation tasks themselves (sample -> rollout per shard, Parquet written), without Ray,
so the process's CPU time is the work's. The randomised job draws each robot's friction,
masses and motors (the issue's ranges below) and judges it in that world, so it keeps
other robots than the fixed job: the figure compared is CPU seconds per kept robot, with
the rejections and fallen trials that drive it. To tell what randomising costs from
which robots it keeps, the fixed job's sampled robots are also babbled (rollout only) in
their drawn worlds and in the fixed one: the same robots, the same postures. Rounds
alternate the jobs, because the same work drifts by ~10% over minutes on a shared machine.
What randomising itself adds, drawing a world and changing a loaded robot's dynamics, is
timed apart: CPU per PyBullet load of the kept robots, fixed against drawn.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from morphid.schemas.generation import GenerateSpec, plan_shards
from morphid.schemas.world import DynamicsRanges, robot_dynamics
from morphid.workers.sim import PhysicsSession
from morphid.workers.tasks import SampledShard, rollout_shard, sample_shard, worker_session

RANGES = DynamicsRanges(
    ground_friction={"low": 0.6, "high": 1.5},
    foot_friction={"low": 0.6, "high": 1.5},
    mass_scale={"low": 0.8, "high": 1.2},
    motor_force={"low": 0.7, "high": 1.0},
    motor_speed={"low": 0.8, "high": 1.2},
)


def run_job(spec: GenerateSpec, root: Path, sampled: list[SampledShard] | None = None) -> dict[str, float]:
    """CPU seconds, rejections and fallen trials of the whole job, written under `root`;
    with `sampled`, the rollouts of those robots only."""
    start = time.process_time()
    shards = sampled or [sample_shard(plan, spec.seed, spec.world) for plan in plan_shards(spec)]
    results = [rollout_shard(shard, spec.babbling, str(root), None, spec.world) for shard in shards]
    return {
        "cpu_s": time.process_time() - start,
        "rejected": sum(sum(r.rejected.values()) for r in results),
        "aborted_trials": sum(row.aborted_trials for r in results for row in r.robots),
        "dropped": sum(r.dropped_for_falls for r in results),
    }


LOADS_PER_ROBOT = 20


def load_cost(session: PhysicsSession, sampled: list[SampledShard], seed: int) -> dict[str, float]:
    """CPU ms per load of the sampled robots, in the fixed world and in drawn ones."""
    robots = [(shard.plan.index, draw, result.code) for shard in sampled for draw, result in shard.robots]
    cost = {}
    for name, ranges in (("fixed", None), ("randomised", RANGES)):
        start = time.process_time()
        for _ in range(LOADS_PER_ROBOT):
            for stream, draw, code in robots:
                session.load(code, robot_dynamics(ranges, seed, stream, draw))
        cost[name] = (time.process_time() - start) / (LOADS_PER_ROBOT * len(robots)) * 1e3
    return cost


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--robots", type=int, default=12)
    parser.add_argument("--trials", type=int, default=2)
    parser.add_argument("--shard-size", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    base = {
        "robots": args.robots,
        "seed": args.seed,
        "shard_size": args.shard_size,
        "babbling": {"trials": args.trials},
    }
    jobs = {"fixed": GenerateSpec(**base), "randomised": GenerateSpec(**base, world=RANGES)}
    sampled = [sample_shard(plan, args.seed) for plan in plan_shards(jobs["fixed"])]  # also warms up
    runs = {name: (spec, None) for name, spec in jobs.items()}
    runs |= {f"{name}, fixed job's robots": (spec, sampled) for name, spec in jobs.items()}
    totals = {name: {"cpu_s": 0.0, "rejected": 0, "aborted_trials": 0, "dropped": 0} for name in runs}
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(args.rounds):
            for k, (name, (spec, robots)) in enumerate(runs.items()):
                for key, value in run_job(spec, Path(tmp) / f"{k}-{round_}", robots).items():
                    totals[name][key] += value
    kept = args.robots * args.rounds
    print(
        f"robots: {args.robots} x {args.rounds} rounds, trials x steps: {args.trials} x {jobs['fixed'].babbling.steps}"
    )
    for name, t in totals.items():
        print(
            f"{name:>32}: {t['cpu_s'] / kept:.3f} CPU s per kept robot; per round: rejected "
            f"{t['rejected'] / args.rounds:.1f}, fallen trials {t['aborted_trials'] / args.rounds:.1f}, "
            f"dropped {t['dropped'] / args.rounds:.1f}"
        )
    for suffix in ("", ", fixed job's robots"):
        ratio = totals[f"randomised{suffix}"]["cpu_s"] / totals[f"fixed{suffix}"]["cpu_s"]
        print(f"randomised / fixed CPU per kept robot{suffix}: {ratio:.3f}")
    loads = load_cost(worker_session(), sampled, args.seed)
    print(f"CPU per robot load: fixed {loads['fixed']:.2f} ms, drawn world {loads['randomised']:.2f} ms")


if __name__ == "__main__":
    main()
