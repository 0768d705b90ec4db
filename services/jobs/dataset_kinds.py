"""What the kinds that write a dataset share: the dataset id they own, shards that are
Parquet files (their writers record size and sha256; a restart checks the size), a commit
at the end, and a cancel that deletes the uncommitted folder."""

from __future__ import annotations

import shutil
from abc import abstractmethod
from typing import Any, ClassVar, TypeVar

from morphid.schemas.dataset_layout import DatasetLayout, ShardIntegrityError
from morphid.schemas.generation import GenerateSpec
from morphid.schemas.jobs import WritesDataset
from morphid.services.jobs.base import JobHandler, JobRun, Refused, dataset_root
from morphid.services.settings import Settings
from morphid.services.store import DatasetTaken, JobStore
from morphid.workers.generate import commit
from morphid.workers.shard_codec import result_from_json, result_to_json

D = TypeVar("D", bound=WritesDataset)


class DatasetHandler(JobHandler[D]):
    """Subclasses say which generation the dataset records (`generation`) and build the tasks."""

    writes_dataset: ClassVar[bool] = True

    def check(self, spec: D, store: JobStore, settings: Settings) -> None:
        """The id the job names is free. That it stays free is the database's to keep
        (JobStore.submit): this only answers the usual case early."""
        if spec.dataset_id is None:
            return
        if (owner := store.dataset_owner(spec.dataset_id)) is not None:
            raise DatasetTaken(spec.dataset_id, owner)
        if DatasetLayout.at(dataset_root(settings, spec.dataset_id)).is_committed():
            raise Refused("dataset_id", f"dataset {spec.dataset_id!r} exists on this server", 409)

    def claims(self, spec: D) -> str | None:
        return spec.dataset_id

    @abstractmethod
    def generation(self, run: JobRun[D]) -> GenerateSpec:
        """What the dataset's info.json records it was made with."""

    def encode(self, value: Any) -> dict[str, Any]:
        return result_to_json(value)

    def intact(self, run: JobRun[D], result: dict[str, Any] | None) -> bool:
        if not result:
            return False
        try:  # by size: shards are renamed into place whole, so a file there is a finished write
            DatasetLayout.at(run.dataset_root).verify_shard(result_from_json(result).shard, content=False)
        except (ShardIntegrityError, FileNotFoundError, OSError):
            return False
        return True

    def finalize(self, run: JobRun[D], results: list[dict[str, Any]]) -> dict[str, Any]:
        shards = [result_from_json(r) for r in results]
        info = commit(self.generation(run), str(run.dataset_root), run.dataset_id, shards)
        return {
            "dataset_id": info.dataset_id,
            "robots": info.counts.robots,
            "trials": info.counts.trials,
            "rejected": info.counts.rejected,
            "dropped_for_falls": info.counts.dropped_for_falls,
            "bytes": sum(s.bytes for s in info.shards),
            "nodes": sorted({r.node_id for r in shards}),
        }

    def discard(self, run: JobRun[D]) -> None:
        """The folder goes only while this job owns the id and holds no meta/info.json:
        never a dataset another job (or `morphid generate --out`) committed there."""
        owner = run.store.dataset_owner(run.dataset_id)
        if owner is not None and owner.id == run.job_id and not DatasetLayout.at(run.dataset_root).is_committed():
            shutil.rmtree(run.dataset_root, ignore_errors=True)
