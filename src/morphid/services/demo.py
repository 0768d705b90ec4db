"""`morphid demo`: the pipeline on embedded defaults, start to finish, on one machine.

For now the demo draws a few valid robots and renders them; the generation, training and
serving stages join as they land.
"""

from __future__ import annotations

import json
from pathlib import Path

from tqdm import tqdm

from morphid.workers.render import render, save_png
from morphid.workers.sampling import take_accepted
from morphid.workers.sim import PhysicsSession


def run_demo(home: Path, robots: int = 4, seed: int = 0) -> list[Path]:
    """Draw `robots` standing robots and render each; returns the PNG paths."""
    out = home / "demo"
    out.mkdir(parents=True, exist_ok=True)
    with PhysicsSession(home / "urdf") as session:
        draws, rejected = take_accepted(session, robots, seed)
        accepted = [result for _, result in draws]
        print(f"validity filter: {len(accepted)} accepted, {sum(rejected.values())} rejected {dict(rejected)}")
        pictures = []
        for result in tqdm(accepted, desc="rendering", unit="robot"):
            image = render(session.load(result.code), result.posture)
            pictures.append(save_png(image, out / f"{result.code}.png"))
            (out / f"{result.code}.json").write_text(json.dumps({"code": str(result.code), "rest_posture_rad": result.posture.angles}))
    for path in pictures:
        print(path)
    return pictures
