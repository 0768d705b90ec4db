"""A picture of identify's evidence: each leg's lowest point against the ground, answer and runner-up.

For the answer and the code that came nearest it (workers.identify.leg_clearance,
runner_up): each leg's lowest point over time relative to the ground the answer was scored
at, the band of the height noise shaded and the frames where the leg stands marked. A true
code has at least two legs on the ground in every frame and none through it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from morphid.schemas.identify import ClearanceOut, CodeClearanceOut, IdentifySettings
from morphid.schemas.morphology import RobotCode
from morphid.schemas.world import SUBSTEP_S
from morphid.workers.identify import Identification, leg_clearance, runner_up

STANCE_STDS = 2.0  # a leg within this many noise stds of the ground stands, in the picture


def clearance_out(answer: Identification, settings: IdentifySettings) -> ClearanceOut:
    """The curves plot_evidence draws, for the web page to draw."""
    codes = []
    sigma = 0.0
    for name, code in _codes(answer):
        clearance, sigma = leg_clearance(answer, code, settings)
        codes.append(CodeClearanceOut(name=name, code=str(code), heights_mm=np.round(1000 * clearance, 2).tolist()))
    return ClearanceOut(noise_mm=1000 * sigma, stance_stds=STANCE_STDS, substep_s=SUBSTEP_S, codes=codes)


def _codes(answer: Identification) -> list[tuple[str, RobotCode]]:
    """The answer, and the code that came nearest it where there is one."""
    codes = [("answer", answer.code), ("runner-up", runner_up(answer))]
    return [(name, code) for name, code in codes if code is not None]


def plot_evidence(answer: Identification, settings: IdentifySettings, path: Path) -> Path:
    """The picture, written to `path` (PNG, or whatever matplotlib reads from the suffix)."""
    codes = _codes(answer)
    figure = Figure(figsize=(11, 2.2 + 2.0 * len(codes)))
    axes = figure.subplots(len(codes), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (name, code) in zip(axes, codes):
        clearance, sigma = leg_clearance(answer, code, settings)
        heights = 1000 * clearance  # mm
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
