"""/v1/datasets: the committed datasets under the home folder."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Path, Query, Response, status
from fastapi.concurrency import run_in_threadpool
from morphid.schemas.dataset_format import DatasetId
from morphid.schemas.dataset_info import DatasetInfo
from morphid.schemas.dataset_layout import NotADatasetError
from morphid.schemas.predict import MAX_TRIALS_PER_REQUEST, RecordingIn
from morphid.services.api.deps import errors, settings
from morphid.services.api.robots import Code, renders
from morphid.services.recordings import recording_json, robot_trials, stored_postures
from morphid.services.renders import Renders
from morphid.services.settings import Settings
from morphid.trainer.dataset import Dataset
from pydantic import BaseModel

router = APIRouter(prefix="/v1/datasets", tags=["datasets"])


class DatasetSummary(BaseModel):
    id: str
    created_at: datetime
    robots: int
    trials: int
    shards: int
    bytes: int


class DatasetView(DatasetSummary):
    info: DatasetInfo  # meta/info.json as committed


def _summary(dataset: Dataset) -> DatasetSummary:
    info = dataset.info
    return DatasetSummary(
        id=info.dataset_id,
        created_at=info.created_at,
        robots=info.counts.robots,
        trials=info.counts.trials,
        shards=len(info.shards),
        bytes=sum(s.bytes for s in info.shards),
    )


@router.get("", response_model=list[DatasetSummary])
def list_datasets(config: Settings = Depends(settings)) -> list[DatasetSummary]:
    """Folders holding a committed dataset (meta/info.json); partial output is not listed."""
    if not config.datasets_dir.is_dir():
        return []
    found = []
    for folder in sorted(config.datasets_dir.iterdir()):
        try:
            found.append(_summary(Dataset.open(folder)))
        except (NotADatasetError, ValueError):
            continue
    return found


def _open(dataset_id: str, config: Settings) -> Dataset:
    try:
        return Dataset.open(config.datasets_dir / dataset_id)
    except NotADatasetError:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no dataset {dataset_id!r}") from None


@router.get("/{dataset_id}", response_model=DatasetView, responses=errors(404, 422))
def show_dataset(dataset_id: Annotated[DatasetId, Path()], config: Settings = Depends(settings)) -> DatasetView:
    dataset = _open(dataset_id, config)
    return DatasetView(**_summary(dataset).model_dump(), info=dataset.info)


class RobotSummary(BaseModel):
    robot_index: int
    code: str
    posture_candidates_simulated: int
    aborted_trials: int


class RobotPage(BaseModel):
    robots: list[RobotSummary]
    total: int


@router.get("/{dataset_id}/robots", response_model=RobotPage, responses=errors(404, 422))
def list_robots(
    dataset_id: Annotated[DatasetId, Path()],
    offset: int = Query(0, ge=0),
    limit: int = Query(50, ge=1, le=500),
    config: Settings = Depends(settings),
) -> RobotPage:
    """A page of meta/robots.parquet, by robot index."""
    table = _open(dataset_id, config).robots().select(list(RobotSummary.model_fields)).sort_by("robot_index")
    return RobotPage(robots=table.slice(offset, limit).to_pylist(), total=table.num_rows)


@router.get("/{dataset_id}/robots/{code}/recording", response_model=RecordingIn, responses=errors(404, 422))
def robot_recording(
    dataset_id: Annotated[DatasetId, Path()],
    code: Code,
    trials: int = Query(MAX_TRIALS_PER_REQUEST, ge=1, le=MAX_TRIALS_PER_REQUEST, description="the first this many"),
    config: Settings = Depends(settings),
) -> dict:
    """The robot's recorded trials as predict and identify take them (a JSON body)."""
    try:
        recorded = robot_trials(_open(dataset_id, config), str(code))
        return recording_json({name: array[:trials] for name, array in recorded.items()})
    except KeyError as e:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(e).strip("'\"")) from None


@router.get(
    "/{dataset_id}/robots/{code}/image.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}, **errors(404, 422, 503)},
)
async def robot_image(
    dataset_id: Annotated[DatasetId, Path()],
    code: Code,
    config: Settings = Depends(settings),
    pictures: Renders = Depends(renders),
) -> Response:
    """The robot standing in the rest posture the dataset stores, the one it was filtered
    and babbled in (no posture search: a new search's own random stream may find none)."""
    postures = await run_in_threadpool(lambda: stored_postures(_open(dataset_id, config)))
    if str(code) not in postures:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"{code} is not a robot of dataset {dataset_id!r}")
    return Response(await pictures.png(code, (dataset_id, postures[str(code)])), media_type="image/png")
