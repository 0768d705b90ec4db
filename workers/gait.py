"""Walking the sine gait of spec 3.2 and the fall test, shared by babbling and the validity filter."""

from __future__ import annotations

import numpy as np
from morphid.schemas.constants import FALL_LIMIT_RAD, PHYSICS_STEPS_PER_SUBSTEP, SUBSTEPS_PER_STEP
from morphid.schemas.gait import SUBSTEP_ANGLES
from morphid.workers.sim import SimRobot


def draw_gait_parameters(rng: np.random.Generator, ranges: tuple[tuple[float, float], ...], steps: int) -> np.ndarray:
    """(steps, 10) parameters drawn uniformly from their (low, high) ranges."""
    low, high = np.asarray(ranges).T
    return rng.uniform(low, high, size=(steps, len(low)))


def has_fallen(robot: SimRobot) -> bool:
    return bool(np.any(np.abs(robot.base_pose().euler[:2]) > FALL_LIMIT_RAD))


def walk_cycle(robot: SimRobot, cycle: np.ndarray, on_substep=None, on_physics_step=None) -> None:
    """Command one gait cycle's targets (16, 12), 30 physics steps each (schemas.gait
    computes them); on_substep(i) is called after each sub-step, e.g. to record the state,
    and on_physics_step() after each physics step (the same physics, stepped one by one)."""
    for sub, target in enumerate(cycle):
        robot.command(target)
        if on_physics_step is None:
            robot.step(PHYSICS_STEPS_PER_SUBSTEP)
        else:
            for _ in range(PHYSICS_STEPS_PER_SUBSTEP):
                robot.step(1)
                on_physics_step()
        if on_substep is not None:
            on_substep(sub)


def rest_from_targets(targets: np.ndarray) -> np.ndarray | None:
    """The normalised rest posture (12,) a babbling trial's targets (T, 12) oscillate about.

    Within a gait cycle each target is theta + alpha sin(wt) + beta cos(wt), linear in
    (theta, alpha, beta): a least-squares fit per cycle and joint over the samples that are
    not clipped at +-1, then the median over cycles. The commands carry no sensor noise,
    so this recovers the posture a trial starts from exactly. None when a joint is clipped
    in every cycle or the trial is not whole gait cycles.
    """
    steps, remainder = divmod(len(targets), SUBSTEPS_PER_STEP)
    if steps == 0 or remainder:
        return None
    cycles = np.asarray(targets, np.float64).reshape(steps, SUBSTEPS_PER_STEP, -1).transpose(0, 2, 1)  # (S, 12, 16)
    design = np.stack([np.ones_like(SUBSTEP_ANGLES), np.sin(SUBSTEP_ANGLES), np.cos(SUBSTEP_ANGLES)], axis=1)  # (16, 3)
    weight = (np.abs(cycles) < 1.0 - 1e-6).astype(np.float64)
    normal = np.einsum("sjt,ta,tb->sjab", weight, design, design)
    usable = weight.sum(axis=-1) >= design.shape[1] + 1
    normal[~usable] = np.eye(design.shape[1])
    solved = np.linalg.solve(normal, np.einsum("sjt,sjt,ta->sja", weight, cycles, design)[..., None])[..., 0, 0]
    theta = np.where(usable, solved, np.nan)
    if np.isnan(theta).all(axis=0).any():
        return None
    return np.nanmedian(theta, axis=0)
