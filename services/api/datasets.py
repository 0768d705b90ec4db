"""/v1/datasets: the committed datasets under the home folder."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Path, status
from morphid.schemas.dataset_format import DatasetId, DatasetInfo
from morphid.schemas.dataset_layout import NotADatasetError
from morphid.services.api.deps import errors, settings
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


@router.get("/{dataset_id}", response_model=DatasetView, responses=errors(404, 422))
def show_dataset(dataset_id: Annotated[DatasetId, Path()], config: Settings = Depends(settings)) -> DatasetView:
    try:
        dataset = Dataset.open(config.datasets_dir / dataset_id)
    except NotADatasetError:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no dataset {dataset_id!r}") from None
    return DatasetView(**_summary(dataset).model_dump(), info=dataset.info)
