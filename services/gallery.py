"""The paper's Fig. 5: renders of held-out robots the model identified completely.

It lives in services because it joins two rooms the import rules keep apart: the
trainer's verdict (which codes were right) and the workers' renderer. Each robot is drawn
in the rest posture its dataset recorded, so no posture search is rerun.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from morphid.schemas.morphology import RobotCode
from morphid.services.recordings import stored_postures
from morphid.trainer.dataset import Dataset
from morphid.trainer.evaluation import Evaluation
from morphid.workers.render import render
from morphid.workers.sim import PhysicsSession

GALLERY_SIZE = 9  # the paper shows nine
TILE_PX = (320, 240)
GALLERY_FILE = "gallery.png"


def render_gallery(
    codes: Sequence[str], dataset: Dataset, path: Path, count: int = GALLERY_SIZE, seed: int = 0
) -> Path | None:
    """A grid of up to `count` of `codes` (drawn at random with `seed`, like the paper's
    selection), each captioned with its code; None when there is nothing to show."""
    if not codes or count < 1:
        return None
    chosen = sorted(np.random.default_rng(seed).choice(sorted(set(codes)), min(count, len(set(codes))), replace=False))
    postures = stored_postures(dataset)
    width, height = TILE_PX
    with tempfile.TemporaryDirectory(prefix="morphid-gallery-") as urdf_dir, PhysicsSession(urdf_dir) as session:
        images = [render(session.load(RobotCode.parse(code)), postures[code], width, height) for code in chosen]
    columns = math.ceil(math.sqrt(len(images)))
    rows = math.ceil(len(images) / columns)
    fig = Figure(figsize=(3.2 * columns, 2.7 * rows))
    for k, ax in enumerate(fig.subplots(rows, columns, squeeze=False).flat):
        ax.axis("off")
        if k < len(images):
            ax.imshow(images[k])
            ax.set_title(chosen[k], fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


def gallery_hook(dataset: Dataset, count: int | None = None) -> Callable[[Evaluation, Path], Mapping[str, str]]:
    """run_training's extend_report: the gallery of the robots the model got fully right
    goes into the report folder, and the report links it (count None: GALLERY_SIZE)."""

    def add(evaluation: Evaluation, folder: Path) -> dict[str, str]:
        path = render_gallery(
            evaluation.correct_codes, dataset, folder / GALLERY_FILE, GALLERY_SIZE if count is None else count
        )
        return {"gallery": path.name} if path is not None else {}

    return add
