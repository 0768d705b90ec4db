"""A picture of identify's evidence: each leg's lowest point against the ground, answer and runner-up.

A true code stands on its legs: in every frame at least two of its four legs reach the
ground, and none goes through it. The picture shows that, or why not: for the answer and
the code that came nearest it, each leg's lowest point over time, relative to the ground
the answer was scored at (with a camera: the fitted ground; without a position: each
frame's lowest point of legs and body), with the band of the height noise shaded and the
frames where the leg stands marked.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from morphid.schemas.morphology import RobotCode
from morphid.schemas.world import SUBSTEP_S
from morphid.workers.identify import Identification
from morphid.workers.identify.height_noise import HeightNoise
from morphid.workers.identify.heights import Frames, body_heights, robot_heights
from morphid.workers.identify.imu_mount_tilt import untilted_frames

STANCE_STDS = 2.0  # a leg within this many noise stds of the ground stands, in the picture


def runner_up(answer: Identification) -> RobotCode | None:
    """The code nearest the answer among its candidates: one leg's next candidate with the
    other leg's best, whichever costs less over the answer (a leg's candidates are scored
    with the other leg's best, on either path); None when neither has one."""
    first, second = answer.search.legs
    rivals = [
        (leg[1].score - leg[0].score, (leg[1], second[0]) if k == 0 else (first[0], leg[1]))
        for k, leg in enumerate((first, second))
        if len(leg) > 1
    ]
    rivals = [(cost, pair) for cost, pair in rivals if pair[0].leg.face != pair[1].leg.face]
    if not rivals:
        return None
    _, (leg1, leg2) = min(rivals, key=lambda r: r[0])
    return RobotCode.from_right_legs(leg1.leg, leg2.leg)


def _heights(answer: Identification, code: RobotCode) -> np.ndarray:
    """(T, 4) each leg's lowest point above the answer's ground, m, frames of every trial."""
    search = answer.search
    if search.placed:
        frames = Frames.placed(search.corrected_trials())
        heights = np.concatenate([robot_heights(z, q, code) for z, q in zip(frames.z_rows, frames.joints)])
        return heights - search.terms.ground_m
    frames = Frames.relative(search.trials)
    if search.terms.imu_mount_tilt_rad is not None:
        frames = untilted_frames(frames, search.terms.imu_mount_tilt_rad)
    out = []
    for z, q in zip(frames.z_rows, frames.joints):
        legs = robot_heights(z, q, code).astype(np.float64)
        out.append(legs - np.minimum(legs.min(axis=1), body_heights(z))[:, None])
    return np.concatenate(out)


def plot_evidence(answer: Identification, noise: HeightNoise, path: Path) -> Path:
    """The picture, written to `path` (PNG, or whatever matplotlib reads from the suffix)."""
    codes = [("answer", answer.code), ("runner-up", runner_up(answer))]
    codes = [(name, code) for name, code in codes if code is not None]
    sigma = noise.frame_m if answer.search.placed else noise.relative_m
    figure = Figure(figsize=(11, 2.2 + 2.0 * len(codes)))
    axes = figure.subplots(len(codes), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (name, code) in zip(axes, codes):
        heights = 1000 * _heights(answer, code)  # mm
        time = SUBSTEP_S * np.arange(len(heights))
        ax.axhspan(-1000 * STANCE_STDS * sigma, 1000 * STANCE_STDS * sigma, color="0.9", zorder=0)
        for leg in range(heights.shape[1]):
            line = ax.plot(time, heights[:, leg], lw=1.0, label=f"leg {leg + 1}")[0]
            stands = np.abs(heights[:, leg]) <= 1000 * STANCE_STDS * sigma
            ax.plot(time[stands], heights[stands, leg], "o", ms=2.5, color=line.get_color())
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylabel("lowest point, mm")
        title = f"{name} {code}"
        if name == "answer":
            verdict = "certified" if answer.certified else f"not certified ({answer.stopped})"
            title += f": {verdict}, margin {answer.margin_nats:.0f} nats over the nearest rival"
        ax.set_title(title, fontsize=9, loc="left")
        ax.set_ylim(bottom=max(-15 * 1000 * sigma, min(-3 * 1000 * sigma, float(heights.min()) - 2.0)))
    axes[0].legend(fontsize=7, ncols=4, loc="upper right")
    axes[-1].set_xlabel("time, s (sub-steps of every trial, one after another)")
    figure.suptitle(
        f"each leg's lowest point against the ground (grey: +-{STANCE_STDS:g} noise stds, dots: the leg stands)",
        fontsize=9,
    )
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    return path
