"""The contract of a job kind: what the API checks at submission and what the dispatcher
asks of a kind (plan the shards, build the Ray task of one, encode its result, finalise).

A kind is a `JobHandler` subclass in a module of its own, registered in
services/jobs/__init__.py; the dispatcher and the API know no kind by name.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Generic, TypeVar, get_args

import ray
from morphid.schemas.dataset_layout import DatasetLayout
from morphid.schemas.generation import BabblingPart, SamplingSpec, ShardPlan, Spec
from morphid.services.settings import Settings
from morphid.services.store import JobRow, JobStore
from morphid.workers.progress import ProgressBoard
from pydantic import ValidationError

if TYPE_CHECKING:
    from ray.actor import ActorHandle

S = TypeVar("S", bound=Spec)
BOARD_POLL_S = 2.0  # how long a progress poll waits for the board before the tick moves on


class Refused(Exception):
    """A spec this server will not run as it stands; the API answers `status_code` with
    errors each naming the field (dotted path below the body), as FastAPI's own do."""

    def __init__(self, field: str, message: str, status_code: int = 422, errors: list[dict] | None = None) -> None:
        super().__init__(message)
        self.status_code = status_code
        self.errors = errors or [{"loc": _loc(field), "msg": message, "type": "value_error"}]

    @classmethod
    def invalid(cls, field: str, error: ValidationError) -> Refused:
        """A nested options model that failed validation: its errors, placed under `field`."""
        details = error.errors(include_url=False, include_context=False)
        return cls(field, str(error), 422, [{**e, "loc": [*_loc(field), *map(str, e["loc"])]} for e in details])


def _loc(field: str) -> list[str]:
    return field.split(".") if field else []


@dataclass
class Plan:
    """A job's shards. `robots` is what its progress counts towards; a job with `epochs`
    counts epochs instead (a train job). `detail` is what the kind's tasks need of the plan."""

    shards: list[ShardPlan]
    robots: int
    epochs: int = 0
    detail: Any = None


class JobRun(Generic[S]):
    """One job as its handler sees it: the spec parsed once, the plan made once and only
    when first needed (a restarted coordinator re-plans a job when it next submits one of
    its shards), and the progress board its tasks report to."""

    def __init__(self, job: JobRow, handler: JobHandler[S], store: JobStore, settings: Settings) -> None:
        self.job_id, self.dataset_id = job.id, job.dataset_id
        self.handler, self.store, self.settings = handler, store, settings
        self.spec: S = handler.spec.model_validate(job.spec)
        self._board: ActorHandle | None = None

    @cached_property
    def plan(self) -> Plan:
        return self.handler.plan(self)

    @property
    def dataset_root(self) -> Path:
        """The folder of the dataset the job writes (kinds that write one)."""
        return dataset_root(self.settings, self.dataset_id)

    @property
    def results_root(self) -> Path:
        """Where a job that writes no dataset keeps its files (an identify job's)."""
        return self.settings.results_dir / self.job_id

    def board(self) -> ActorHandle:
        if self._board is None:
            self._board = ProgressBoard.remote()
        return self._board

    def reported(self) -> int | None:
        """What the job's tasks last reported (robots, or a train task's epochs); None when
        none has a board or it did not answer in time."""
        if self._board is None:
            return None
        try:
            return ray.get(self._board.robots_done.remote(), timeout=BOARD_POLL_S)
        except ray.exceptions.GetTimeoutError:
            return None

    def close(self) -> None:
        if self._board is not None:
            ray.kill(self._board)
            self._board = None


class JobHandler(ABC, Generic[S]):
    """One job kind. Subclasses set `spec` (a model in schemas/jobs.py whose `kind` is a
    Literal) and implement plan, task and finalize; the rest have defaults."""

    spec: ClassVar[type[Spec]]
    writes_dataset: ClassVar[bool] = False  # its output is datasets/<dataset_id>, owned by the job

    @property
    def kind(self) -> str:
        (kind,) = get_args(self.spec.model_fields["kind"].annotation)
        return kind

    def check(self, spec: S, store: JobStore, settings: Settings) -> None:
        """Refused when this server cannot run the spec (what the spec itself cannot know)."""

    def claims(self, spec: S) -> str | None:
        """The dataset id the job names as its output, which the store records as owned."""
        return None

    @abstractmethod
    def plan(self, run: JobRun[S]) -> Plan:
        """Deterministic, so a restarted coordinator plans the same shards."""

    @abstractmethod
    def task(self, run: JobRun[S], shard: ShardPlan) -> ray.ObjectRef: ...

    def encode(self, value: Any) -> dict[str, Any]:
        """A finished task's value as the JSON its shard row keeps."""
        return dict(value)

    def intact(self, run: JobRun[S], result: dict[str, Any] | None) -> bool:
        """Whether a done shard's output is still as recorded (else it runs again)."""
        return True

    @abstractmethod
    def finalize(self, run: JobRun[S], results: list[dict[str, Any]]) -> dict[str, Any]:
        """The job's result, from its shards' results in index order."""

    def discard(self, run: JobRun[S]) -> None:
        """Delete what a cancelled job wrote and will never commit."""


def dataset_root(settings: Settings, dataset_id: str) -> Path:
    return settings.datasets_dir / dataset_id


def check_limits(spec: Spec, settings: Settings) -> None:
    """This server's limits on robots, trials and steps, for the kinds that sample or babble."""
    if isinstance(spec, SamplingSpec):
        check_robots(spec.robots, settings)
    if isinstance(spec, BabblingPart):
        for field, value, limit in (
            ("trials", spec.babbling.trials, settings.max_trials_per_robot),
            ("steps", spec.babbling.steps, settings.max_steps_per_trial),
        ):
            if value > limit:
                raise Refused(f"babbling.{field}", f"{value} {field} is over this server's limit of {limit}", 413)


def check_robots(robots: int, settings: Settings) -> None:
    if robots > settings.max_robots_per_job:
        limit = settings.max_robots_per_job
        raise Refused("robots", f"{robots} robots is over this server's limit of {limit} per job", 413)


def require_dataset(settings: Settings, dataset_id: str) -> Path:
    """The folder of a committed dataset of this server, which the job reads."""
    root = dataset_root(settings, dataset_id)
    if not DatasetLayout.at(root).is_committed():
        raise Refused("dataset_id", f"no committed dataset {dataset_id!r} on this server")
    return root
