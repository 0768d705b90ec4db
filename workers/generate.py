"""A whole generation on Ray: sample -> rollout per shard, then commit the dataset.

Local Ray is started when no address is given; a cluster is joined when one is. The
dataset folder must be reachable by every worker (local disk on one machine, shared
storage or an object store URI on a cluster).
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable
from datetime import UTC, datetime

import ray
from morphid.schemas import constants as C
from morphid.schemas.dataset_format import robots_schema
from morphid.schemas.dataset_info import DatasetCounts, DatasetInfo
from morphid.schemas.dataset_layout import DatasetLayout
from morphid.schemas.generation import GenerateSpec, ShardPlan, plan_shards
from morphid.schemas.ray_connection import connect_ray
from morphid.schemas.version import __version__
from morphid.workers.progress import ProgressBoard
from morphid.workers.scheduling import Progress, ShardPool
from morphid.workers.shard_writer import commit_dataset, rows_to_table
from morphid.workers.tasks import ShardResult, rollout_task, sample_task

PROGRESS_INTERVAL_S = 1.0


class DatasetExistsError(FileExistsError):
    """The output folder already holds a committed dataset; nothing is overwritten."""


def physics_settings() -> dict:
    """The simulation constants a dataset was made with, for its info.json."""
    return {
        "engine": "pybullet",
        "gravity_m_s2": list(C.GRAVITY_M_S2),
        "time_step_s": C.TIME_STEP_S,
        "solver_iterations": C.SOLVER_ITERATIONS,
        "lateral_friction": C.LATERAL_FRICTION,
        "motor_force_nm": C.MOTOR_FORCE_NM,
        "motor_max_velocity_rad_s": C.MOTOR_MAX_VELOCITY_RAD_S,
        "target_scale_rad": C.TARGET_SCALE_RAD,
        "physics_steps_per_substep": C.PHYSICS_STEPS_PER_SUBSTEP,
        "substeps_per_step": C.SUBSTEPS_PER_STEP,
        "start_position_m": list(C.START_POSITION_M),
        "fall_limit_rad": C.FALL_LIMIT_RAD,
        "upright_limit_rad": C.UPRIGHT_LIMIT_RAD,
    }


def submit_shard(
    plan: ShardPlan,
    spec: GenerateSpec,
    root: str,
    progress: ray.actor.ActorHandle | None = None,
) -> ray.ObjectRef:
    """One shard's sample -> rollout chain; Ray passes the sample result straight on."""
    sampled = sample_task.remote(plan, spec.seed, spec.world)
    return rollout_task.remote(sampled, spec.babbling, root, progress, spec.world)


def commit(spec: GenerateSpec, root: str, dataset_id: str, results: list[ShardResult]) -> DatasetInfo:
    """Publish the dataset from its shards' results (info.json is written last)."""
    results = sorted(results, key=lambda r: r.shard.name)
    rows = [row for r in results for row in r.robots]
    rejected: collections.Counter = collections.Counter()
    for r in results:
        rejected.update(r.rejected)
    info = DatasetInfo(
        generator_version=__version__,
        created_at=datetime.now(UTC),
        dataset_id=dataset_id,
        physics=physics_settings(),
        generation=spec,
        counts=DatasetCounts(
            robots=len(rows),
            trials=sum(r.shard.rows for r in results),
            rejected=dict(rejected),
            dropped_for_falls=sum(r.dropped_for_falls for r in results),
        ),
    )
    shards = [r.shard for r in results]
    robots = rows_to_table(rows, robots_schema(spec.randomised))
    return commit_dataset(root, info, robots, shards, hashed_by_writers=True)


def refuse_existing(root: str) -> None:
    if DatasetLayout.at(root).is_committed():
        raise DatasetExistsError(f"{root} already holds a committed dataset (meta/info.json); choose another --out")


def run_generation(
    spec: GenerateSpec,
    root: str,
    dataset_id: str,
    ray_address: str | None = None,
    num_workers: int | None = None,
    on_progress: Callable[[Progress], None] | None = None,
    max_in_flight: int | None = None,
) -> DatasetInfo:
    """Generate and commit a dataset; blocks until done.

    At most `max_in_flight` shards run at once (default: as many as Ray has CPUs), so a
    large job does not flood the scheduler; on_progress is called about once a second.
    """
    refuse_existing(root)
    connect_ray(ray_address, num_workers)
    start = time.perf_counter()
    plans = plan_shards(spec)
    pool: ShardPool[ShardPlan] = ShardPool(max_in_flight)
    board = ProgressBoard.remote()
    queued, results = list(reversed(plans)), []
    while queued or pool:
        for _ in range(min(pool.free(), len(queued))):
            plan = queued.pop()
            pool.add(submit_shard(plan, spec, root, board), plan)
        results += [ray.get(ref) for _, ref in pool.finished(PROGRESS_INTERVAL_S)]
        if on_progress is not None:
            robots = ray.get(board.robots_done.remote())
            on_progress(Progress(len(results), len(plans), robots, spec.robots, time.perf_counter() - start))
    ray.kill(board)
    return commit(spec, root, dataset_id, results)
