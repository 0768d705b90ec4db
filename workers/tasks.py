"""The two units of generation work and their Ray task wrappers.

*sample* draws a shard's robots (codes that pass the validity filter); *rollout* babbles
them into the shard's Parquet file. A shard's name and content depend only on (job seed,
shard index) and the job's world ranges, if any (each robot's world is drawn from its own
address, schemas.world.robot_dynamics): a retried or duplicated task rewrites the same
bytes, atomically, so no robot is added or lost. A robot that keeps falling is replaced by the next valid draw of
the same stream, so robot indices stay dense.
"""

from __future__ import annotations

import collections
import os
import time
from dataclasses import dataclass
from typing import Annotated

import ray
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.dataset_format import RobotRow, TrialRecord, WorldRobotRow, shard_name
from morphid.schemas.dataset_info import ShardInfo
from morphid.schemas.generation import ShardPlan
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import RobotCode
from morphid.schemas.world import DynamicsRanges, robot_dynamics
from morphid.workers.babbling import babble_robot
from morphid.workers.identify import Identification, Prior, Trial, identify
from morphid.workers.posture import FilterResult, RestPosture
from morphid.workers.render import standing_png
from morphid.workers.sampling import accepted_draws, take_accepted
from morphid.workers.shard_writer import write_shard
from morphid.workers.sim import PhysicsSession
from pydantic import Field

TASK_RETRIES = 3  # retries after a worker dies mid-task
WORKER_NICENESS = 10  # physics is batch work: a coordinator or API sharing the machine goes first

_session: PhysicsSession | None = None


def worker_session() -> PhysicsSession:
    """This process's physics session, created on first use (and the process niced)."""
    global _session
    if _session is None:
        os.nice(WORKER_NICENESS)
        _session = PhysicsSession()
    return _session


@dataclass(frozen=True)
class SampledShard:
    plan: ShardPlan
    seed: int
    robots: list[tuple[int, FilterResult]]  # (draw index, accepted verdict)
    rejected: dict[str, int]
    next_draw: int


@dataclass(frozen=True)
class ShardResult:
    shard: ShardInfo
    # a randomised job's rows carry their worlds; tried first, so a stored row keeps its world
    robots: list[Annotated[WorldRobotRow | RobotRow, Field(union_mode="left_to_right")]]
    rejected: dict[str, int]
    dropped_for_falls: int
    seconds: float = 0.0
    node_id: str = ""  # the Ray node that wrote the shard


def sample_shard(plan: ShardPlan, seed: int, world: DynamicsRanges | None = None) -> SampledShard:
    robots, rejected = take_accepted(worker_session(), plan.robots, seed, plan.index, world)
    return SampledShard(plan, seed, robots, dict(rejected), robots[-1][0] + 1)


def rollout_shard(
    sampled: SampledShard,
    settings: BabblingSettings,
    root: str,
    progress: ray.actor.ActorHandle | None = None,
    world: DynamicsRanges | None = None,
) -> ShardResult:
    """Babble the sampled robots, each in its world, into the shard; a robot dropped for
    falls is replaced by the stream's next accepted draw."""
    start = time.perf_counter()
    session = worker_session()
    plan, rejected = sampled.plan, collections.Counter(sampled.rejected)
    candidates = iter(sampled.robots)
    replacements = accepted_draws(session, sampled.seed, rejected, plan.index, sampled.next_draw, world)
    rows: list[RobotRow] = []
    records: list[TrialRecord] = []
    dropped = 0
    while len(rows) < plan.robots:
        draw, result = next(candidates, None) or next(replacements)
        dynamics = robot_dynamics(world, sampled.seed, plan.index, draw)
        robot = session.load(result.code, dynamics)
        index = plan.first_robot + len(rows)  # a dropped robot's index goes to the next
        recording = babble_robot(
            robot, result.posture, settings, sampled.seed, (plan.index, draw), code=result.code, robot_index=index
        )
        if recording.dropped:
            dropped += 1
            continue
        records += recording.trials
        labels = result.code.labels
        row = RobotRow(
            robot_index=index,
            code=str(result.code),
            leg_class=labels.leg,
            joint_codes=labels.joints,
            rest_posture=result.posture.angles,
            rest_base_position=result.posture.base_position,
            rest_base_orientation=result.posture.base_orientation,
            urdf_sha256=robot.urdf_sha256,
            posture_candidates_simulated=result.simulated,
            aborted_trials=recording.aborted_trials,
        )
        rows.append(row if world is None else WorldRobotRow.of(row, dynamics))
        if progress is not None:
            progress.report.remote(plan.index, len(rows))
    info = write_shard(records, root, shard_name(plan.index))
    node = ray.get_runtime_context().get_node_id() if ray.is_initialized() else ""
    return ShardResult(info, rows, dict(rejected), dropped, time.perf_counter() - start, node)


sample_task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(sample_shard)
rollout_task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(rollout_shard)


def identify_trials(trials: list[Trial], settings: IdentifySettings, prior: Prior | None = None) -> Identification:
    return identify(worker_session(), trials, settings, prior)


# Interactive: a request waits on it, so it takes no CPU slot that queued shards could hold
# (it would otherwise wait behind a whole generation job).
identify_task = ray.remote(num_cpus=0, max_retries=TASK_RETRIES)(identify_trials)


def render_standing(code: RobotCode, posture: RestPosture | None = None) -> bytes | None:
    return standing_png(worker_session(), code, posture)


# Interactive like identify, and bounded by the API (services/renders), not by CPU slots.
render_task = ray.remote(num_cpus=0, max_retries=TASK_RETRIES)(render_standing)
