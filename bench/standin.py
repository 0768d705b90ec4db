"""A stand-in for the physics: shards of the real schema and a realistic size, no PyBullet.

The paper's 160k robots cost ~15 core-days of physics, which this machine cannot spend,
so the scale benchmark replaces only the rollout. Everything after it is production code:
the real shard writer (write_shard), ShardResult and its JSON, the dispatcher, the
commit and the readers. Codes are real family members (sample_code), targets are the real
sine gait (trial_targets) of drawn parameters, and the recorded states are smooth random
walks in float32 whose Parquet size per trial is within a few percent of real shards
(bench/scale.py prints both), so shard bytes, hashing and reading cost what they would.
"""

from __future__ import annotations

import hashlib
from datetime import UTC, datetime

import numpy as np
import pyarrow as pa
import ray
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.constants import NUM_JOINTS, TARGET_SCALE_RAD
from morphid.schemas.dataset_format import RobotRow, shard_name, trial_schema
from morphid.schemas.dataset_info import DatasetCounts, DatasetInfo
from morphid.schemas.gait import trial_targets
from morphid.schemas.generation import GenerateSpec, ShardPlan
from morphid.schemas.morphology import RobotCode, sample_code
from morphid.workers.gait import draw_gait_parameters
from morphid.workers.generate import physics_settings
from morphid.workers.shard_writer import write_shard
from morphid.workers.tasks import ShardResult

STANDIN_SEED = 15  # mixes with the job seed and shard index, so shards differ and repeat exactly
STATE_NOISE = 0.002  # per sub-step step of the random walks (m, or rad): the real recordings' jitter


def _column(field: pa.Field, values: np.ndarray) -> pa.Array:
    if not pa.types.is_fixed_size_list(field.type):
        return pa.array(values, type=field.type)
    flat = np.ascontiguousarray(values, dtype=field.type.value_type.to_pandas_dtype()).reshape(-1)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=field.type)


def _trials(
    rng: np.random.Generator, codes: list[RobotCode], first: int, settings: BabblingSettings
) -> tuple[pa.Table, np.ndarray]:
    """(trials of the shard's robots in trial_schema, their rest postures (robots, 12) normalised)."""
    n, trials, T = len(codes), settings.trials, settings.substeps
    rest = rng.uniform(-0.5, 0.5, (n, NUM_JOINTS)).astype(np.float32)
    parameters = np.stack(
        [draw_gait_parameters(rng, settings.gait_ranges, settings.steps) for _ in range(n * trials)]
    ).astype(np.float32)
    robot_rest = np.repeat(rest, trials, axis=0)
    targets = trial_targets(robot_rest, parameters)
    walk = np.cumsum(rng.normal(0.0, STATE_NOISE, size=(n * trials, T + 1, 3 + 4 + NUM_JOINTS)), axis=1)
    orientation = walk[..., 3:7] + (0.0, 0.0, 0.0, 1.0)
    orientation /= np.linalg.norm(orientation, axis=-1, keepdims=True)
    labels = [code.labels for code in codes for _ in range(trials)]
    columns = {
        "robot_index": np.repeat(np.arange(first, first + n), trials),
        "code": [str(code) for code in codes for _ in range(trials)],
        "trial": np.tile(np.arange(trials), n),
        "leg_class": [label.leg for label in labels],
        "leg_class_unordered": [label.leg_unordered for label in labels],
        "joint_codes": np.array([label.joints for label in labels]),
        "gait_parameters": parameters,
        "rest_targets": robot_rest,
        "base_position": walk[..., :3] + (0.0, 0.0, 0.12),
        "base_orientation": orientation,
        "joint_positions": np.concatenate([robot_rest[:, None], targets], axis=1) * TARGET_SCALE_RAD * 0.8
        + walk[..., 7:],
        "targets": targets,
    }
    schema = trial_schema(settings.steps)
    return pa.Table.from_arrays([_column(f, columns[f.name]) for f in schema], schema=schema), rest


def standin_rollout(plan: ShardPlan, spec: GenerateSpec, root: str) -> ShardResult:
    """The shard `plan` of a generate job as the real rollout would return it."""
    rng = np.random.default_rng([STANDIN_SEED, spec.seed, plan.index])
    codes = [sample_code(rng) for _ in range(plan.robots)]
    table, rest = _trials(rng, codes, plan.first_robot, spec.babbling)
    rows = [
        RobotRow(
            plan.first_robot + k,
            str(code),
            code.labels.leg,
            code.labels.joints,
            tuple(rest[k] * TARGET_SCALE_RAD),
            (0.0, 0.0, 0.12),
            (0.0, 0.0, 0.0, 1.0),
            hashlib.sha256(str(code).encode()).hexdigest(),
            1,
            0,
        )
        for k, code in enumerate(codes)
    ]
    info = write_shard(table, root, shard_name(plan.index))
    node = ray.get_runtime_context().get_node_id() if ray.is_initialized() else ""
    return ShardResult(info, rows, {}, 0, 0.0, node)


standin_task = ray.remote(num_cpus=1)(standin_rollout)


def standin_submit(plan: ShardPlan, spec: GenerateSpec, root: str, progress=None) -> ray.ObjectRef:
    """The dispatcher's submit_shard with the stand-in in place of sample -> rollout (the
    progress board is still made and polled each tick; the stand-in reports nothing to it)."""
    return standin_task.remote(plan, spec, root)


def standin_info(dataset_id: str, spec: GenerateSpec, results: list[ShardResult]) -> DatasetInfo:
    """The info.json a commit of stand-in shards records (the benches commit it themselves,
    so that each times only what it measures)."""
    return DatasetInfo(
        generator_version="scale-bench",
        created_at=datetime.now(UTC),
        dataset_id=dataset_id,
        physics=physics_settings(),
        generation=spec,
        counts=DatasetCounts(robots=sum(len(r.robots) for r in results), trials=sum(r.shard.rows for r in results)),
    )
