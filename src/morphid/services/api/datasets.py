"""/v1/datasets: the committed datasets under the home folder."""

from __future__ import annotations

from fastapi import APIRouter, Depends, HTTPException, status

from morphid.schemas.dataset_format import NotADatasetError, validate_dataset_id
from morphid.services.api.deps import field_error, settings
from morphid.services.settings import Settings
from morphid.trainer.dataset import Dataset

router = APIRouter(prefix="/v1/datasets", tags=["datasets"])


def _summary(dataset: Dataset) -> dict:
    info = dataset.info
    return {"id": info.dataset_id, "created_at": info.created_at, "robots": info.counts.robots,
            "trials": info.counts.trials, "shards": len(info.shards), "bytes": sum(s.bytes for s in info.shards)}


@router.get("")
def list_datasets(config: Settings = Depends(settings)) -> list[dict]:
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


@router.get("/{dataset_id}")
def show_dataset(dataset_id: str, config: Settings = Depends(settings)) -> dict:
    try:
        validate_dataset_id(dataset_id)
    except ValueError as e:
        raise field_error("dataset_id", str(e), where="path") from None
    try:
        dataset = Dataset.open(config.datasets_dir / dataset_id)
    except NotADatasetError:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"no dataset {dataset_id!r}") from None
    return {**_summary(dataset), "info": dataset.info.model_dump(mode="json")}
