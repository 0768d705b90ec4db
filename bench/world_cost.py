"""Generation cost with randomised worlds against the fixed world: the same job side by side.

    .venv/bin/python bench/world_cost.py [--robots 12] [--trials 2] [--shard-size 4] [--rounds 2]

Both jobs (the same seed, robots and babbling) run in this one process through the
generation tasks themselves (sample -> rollout per shard, Parquet written), without Ray,
so the process's CPU time is the work's. The randomised job draws each robot's friction,
masses and motors (the issue's ranges below) and judges it in that world, so it keeps
other robots than the fixed job: the figure compared is CPU seconds per kept robot, with
the rejections and fallen trials that drive it. Rounds alternate the two jobs, because
the same work drifts by ~10% over minutes on a shared machine.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from morphid.schemas.generation import GenerateSpec, plan_shards
from morphid.schemas.world import DynamicsRanges
from morphid.workers.tasks import rollout_shard, sample_shard

RANGES = DynamicsRanges(
    ground_friction={"low": 0.6, "high": 1.5},
    foot_friction={"low": 0.6, "high": 1.5},
    mass_scale={"low": 0.8, "high": 1.2},
    motor_force={"low": 0.7, "high": 1.0},
    motor_speed={"low": 0.8, "high": 1.2},
)


def run_job(spec: GenerateSpec, root: Path) -> dict[str, float]:
    """CPU seconds, rejections and fallen trials of the whole job, written under `root`."""
    start = time.process_time()
    results = [
        rollout_shard(sample_shard(plan, spec.seed, spec.world), spec.babbling, str(root), None, spec.world)
        for plan in plan_shards(spec)
    ]
    return {
        "cpu_s": time.process_time() - start,
        "rejected": sum(sum(r.rejected.values()) for r in results),
        "aborted_trials": sum(row.aborted_trials for r in results for row in r.robots),
        "dropped": sum(r.dropped_for_falls for r in results),
    }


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
    totals = {name: {"cpu_s": 0.0, "rejected": 0, "aborted_trials": 0, "dropped": 0} for name in jobs}
    with tempfile.TemporaryDirectory() as tmp:
        run_job(jobs["fixed"], Path(tmp) / "warm")  # imports, the body mesh, PyBullet's first client
        for round_ in range(args.rounds):
            for name, spec in jobs.items():
                for key, value in run_job(spec, Path(tmp) / f"{name}-{round_}").items():
                    totals[name][key] += value
    kept = args.robots * args.rounds
    print(
        f"robots: {args.robots} x {args.rounds} rounds, trials x steps: {args.trials} x {jobs['fixed'].babbling.steps}"
    )
    for name, t in totals.items():
        print(
            f"{name:>10}: {t['cpu_s'] / kept:.3f} CPU s per kept robot; per round: rejected "
            f"{t['rejected'] / args.rounds:.1f}, fallen trials {t['aborted_trials'] / args.rounds:.1f}, "
            f"dropped {t['dropped'] / args.rounds:.1f}"
        )
    ratio = totals["randomised"]["cpu_s"] / totals["fixed"]["cpu_s"]
    print(f"randomised / fixed CPU per kept robot: {ratio:.3f}")


if __name__ == "__main__":
    main()
