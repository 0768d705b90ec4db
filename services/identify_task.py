"""An identify job: every chosen robot of a committed dataset identified with no trained
model (workers/identify), one Ray task per dataset shard holding chosen robots.

Each task writes its robots' results atomically to results/<job id>/<shard name>; the
job's end combines them into results.parquet and scores them with the paper's metrics
(trainer/metrics) in metrics.json. An optional registered model turns into a per-robot
`Prior` that reorders the candidates before they are replayed. The task lives in
services because it needs both the physics (workers) and the classifier (trainer).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.fs as pafs
import pyarrow.parquet as pq
import ray
from morphid.schemas.constants import SUBSTEPS_PER_STEP
from morphid.schemas.dataset_format import RAW_COLUMNS, column_array, parquet_bytes
from morphid.schemas.dataset_layout import file_sha256
from morphid.schemas.files import write_atomic
from morphid.schemas.jobs import IdentifyJob
from morphid.schemas.model_inputs import trial_inputs
from morphid.schemas.morphology import RobotCode
from morphid.services.identification import features_prior
from morphid.services.world_buckets import world_metrics
from morphid.trainer.dataset import Dataset
from morphid.trainer.metrics import score
from morphid.trainer.registry import ModelRegistry, RegisteredModel
from morphid.workers.tasks import TASK_RETRIES

RESULTS_FILE = "results.parquet"
METRICS_FILE = "metrics.json"


class IdentifyPlanError(ValueError):
    """The job cannot be planned on this dataset (a code not in it, nothing to identify,
    a model that does not fit); the message names the field."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class IdentifyShard:
    index: int  # the job's shard index: position of the dataset shard in info.json
    name: str  # the dataset shard's file name, also the name of this shard's results file
    robots: tuple[int, ...]  # chosen robot indices in it, ascending


@dataclass(frozen=True)
class IdentifyPlan:
    shards: list[IdentifyShard]
    robots: int
    model: RegisteredModel | None  # the version resolved when the plan was made


def chosen_robots(dataset: Dataset, spec: IdentifyJob) -> list[int]:
    """Robot indices to identify, ascending; IdentifyPlanError naming codes not in the dataset."""
    table = dataset.robots().select(["robot_index", "code"])
    indices, codes = table.column("robot_index").to_pylist(), table.column("code").to_pylist()
    if spec.robots is None:
        chosen = sorted(indices)
    else:
        by_code: dict[str, list[int]] = {}
        for index, code in zip(indices, codes):
            by_code.setdefault(code, []).append(index)
        missing = [c for c in spec.robots if c not in by_code]
        if missing:
            shown = ", ".join(missing[:5]) + (f" and {len(missing) - 5} more" if len(missing) > 5 else "")
            raise IdentifyPlanError("robots", f"not robots of dataset {spec.dataset_id!r}: {shown}")
        chosen = sorted(i for c in spec.robots for i in by_code[c])
    if spec.max_robots is not None:
        chosen = chosen[: spec.max_robots]
    if not chosen:
        raise IdentifyPlanError("dataset_id", f"dataset {spec.dataset_id!r} has no robots to identify")
    return chosen


def resolve_model(spec: IdentifyJob, dataset: Dataset, models_dir: Path) -> RegisteredModel | None:
    """The prior's model (ModelNotFoundError, or IdentifyPlanError when it reads windows of
    another length than the dataset's trials)."""
    if spec.model is None:
        return None
    registered = ModelRegistry(models_dir).get(spec.model, spec.version)
    window = dataset.info.generation.babbling.steps * SUBSTEPS_PER_STEP
    if registered.card.architecture.window != window:
        raise IdentifyPlanError(
            "model",
            f"model {registered.name!r} v{registered.version} reads windows of "
            f"{registered.card.architecture.window} sub-steps; dataset {spec.dataset_id!r} "
            f"records {window} per trial",
        )
    return registered


def plan_identify(dataset: Dataset, spec: IdentifyJob, models_dir: Path) -> IdentifyPlan:
    """One shard per dataset shard holding chosen robots (reads each shard's robot_index)."""
    chosen = set(chosen_robots(dataset, spec))
    model = resolve_model(spec, dataset, models_dir)
    shards = []
    for index, info in enumerate(dataset.info.shards):
        present = dataset.layout.read_shard(info.name, ["robot_index"]).column("robot_index").to_pylist()
        mine = tuple(sorted(chosen.intersection(present)))
        if mine:
            shards.append(IdentifyShard(index, info.name, mine))
    found = sum(len(s.robots) for s in shards)
    if found != len(chosen):
        raise IdentifyPlanError(
            "dataset_id",
            f"dataset {spec.dataset_id!r}: {len(chosen) - found} chosen robots "
            "are in meta/robots.parquet but in no shard",
        )
    return IdentifyPlan(shards, found, model)


# --- the task ----------------------------------------------------------------------------


def identify_shard(
    dataset_root: str,
    shard: IdentifyShard,
    spec: IdentifyJob,
    model: tuple[str, int] | None,
    out_path: str,
    board: Any | None = None,
) -> dict[str, Any]:
    """Identify the shard's chosen robots (with the prior of `model`, its folder and
    version, if given); write their rows to `out_path` atomically and return what the
    coordinator records: file, robots, sha256, bytes, model_version."""
    from morphid.trainer.predict import Predictor
    from morphid.workers.identify import Trial, identify, results_schema
    from morphid.workers.tasks import worker_session

    dataset = Dataset.open(dataset_root)
    info = next(s for s in dataset.info.shards if s.name == shard.name)
    dataset.layout.verify_shard(info)  # never identify from altered bytes
    table = dataset.layout.read_shard(shard.name, ["robot_index", "code", "trial", *RAW_COLUMNS])
    table = table.filter(pc.is_in(table.column("robot_index"), value_set=pa.array(shard.robots, pa.int64())))
    table = table.sort_by([("robot_index", "ascending"), ("trial", "ascending")])
    predictor = Predictor.load(model[0]) if model is not None else None
    session = worker_session()
    rows: list[dict[str, Any]] = []
    for robot_index in shard.robots:
        robot = table.filter(pc.equal(table.column("robot_index"), robot_index))
        if robot.num_rows == 0:
            raise LookupError(f"robot {robot_index} is not in {shard.name}")
        if spec.trials_per_robot is not None:
            robot = robot.slice(0, spec.trials_per_robot)
        arrays = {name: column_array(robot, name).astype(np.float64) for name in RAW_COLUMNS}
        trials = [Trial(*(arrays[name][k] for name in RAW_COLUMNS)) for k in range(robot.num_rows)]
        prior = _prior(predictor, arrays) if predictor is not None else None
        result = identify(session, trials, spec.identify, prior)
        rows.append(result.results_row(robot_index, robot.column("code")[0].as_py(), len(trials)))
        if board is not None:
            board.report.remote(shard.index, len(rows))
    write_atomic(out_path, parquet_bytes(pa.Table.from_pylist(rows, schema=results_schema())))
    return {
        "file": shard.name,
        "robots": len(rows),
        "sha256": file_sha256_local(out_path),
        "bytes": os.path.getsize(out_path),
        "model_version": model[1] if model is not None else None,
    }


identify_shard_task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(identify_shard)


def _prior(predictor, arrays: dict[str, np.ndarray]):
    """The classifier's per-head log-probabilities for one robot, its trials combined."""
    features = trial_inputs(*(arrays[name].astype(np.float32) for name in RAW_COLUMNS))
    if features.shape[1] != predictor.window:
        raise ValueError(
            f"the model reads windows of {predictor.window} sub-steps, the trials have {features.shape[1]}"
        )
    return features_prior(predictor, features)


# --- files and the end of the job --------------------------------------------------------


def file_sha256_local(path: str | os.PathLike[str]) -> str:
    return file_sha256(pafs.LocalFileSystem(), os.path.abspath(path))


def shard_file_intact(folder: Path, result: dict | None) -> bool:
    """Whether a done shard's results file is still there with the recorded sha256."""
    if not result or "file" not in result:
        return False
    path = folder / result["file"]
    try:
        return path.stat().st_size == result["bytes"] and file_sha256_local(path) == result["sha256"]
    except OSError:
        return False


def _label_rows(codes: list[str]) -> np.ndarray:
    rows = []
    for code in codes:
        labels = RobotCode.parse(code).labels
        rows.append([labels.leg, *labels.joints])
    return np.array(rows, dtype=np.int64)


def identify_metrics(table: pa.Table) -> dict[str, Any]:
    """The paper's metrics of identified against true codes, and the identifier's own:
    certified rate, certified-but-wrong count, CPU seconds per robot."""
    true, found = table.column("code").to_pylist(), table.column("identified_code").to_pylist()
    certified = np.array(table.column("certified").to_pylist(), dtype=bool)
    correct = np.array([a == b for a, b in zip(true, found)], dtype=bool)
    seconds = np.array(table.column("seconds").to_pylist(), dtype=np.float64)
    replays = np.array(table.column("replays").to_pylist(), dtype=np.float64)
    return {
        **score(_label_rows(found), _label_rows(true)).to_dict(),
        "certified": int(certified.sum()),
        "certified_rate": float(certified.mean()),
        "wrong_certified": int((certified & ~correct).sum()),
        "uncertified_correct": int((~certified & correct).sum()),
        "seconds_p50": float(np.median(seconds)),
        "seconds_p90": float(np.quantile(seconds, 0.9)),
        "seconds_total": float(seconds.sum()),
        "replays_mean": float(replays.mean()),
    }


def finalize_identify(
    home: Path, folder: Path, spec: IdentifyJob, shard_results: list[dict], robots: pa.Table | None = None
) -> dict[str, Any]:
    """results.parquet (every robot, by index) and metrics.json; the job's result, with
    paths relative to the home. Given the dataset's `robots` of a randomised world, the
    metrics hold `by_world` too (services.world_buckets)."""
    table = pa.concat_tables([pq.read_table(folder / r["file"]) for r in shard_results])
    table = table.sort_by("robot_index")
    write_atomic(folder / RESULTS_FILE, parquet_bytes(table))
    metrics = identify_metrics(table)
    if robots is not None and (by_world := world_metrics(robots, table)):
        metrics["by_world"] = by_world
    versions = sorted({r["model_version"] for r in shard_results if r.get("model_version") is not None})
    summary = {
        "dataset_id": spec.dataset_id,
        "robots": table.num_rows,
        "model": spec.model,
        "model_versions": versions,
        "settings": spec.identify.model_dump(mode="json"),
    }
    write_atomic(folder / METRICS_FILE, (json.dumps({**summary, "metrics": metrics}, indent=2) + "\n").encode())
    relative = folder.relative_to(home).as_posix()
    return {
        **summary,
        "results": f"{relative}/{RESULTS_FILE}",
        "metrics_file": f"{relative}/{METRICS_FILE}",
        "metrics": metrics,
    }
