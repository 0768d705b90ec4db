"""`morphid babble [CODE] -o plan.csv`: the babble plan a robot plays, per joint name, with times.

Writes plan.csv (trial, time_s and one column per joint, leg1_joint1 .. leg4_joint3, in
rad to 17 digits, so the float32 targets read back exactly, held per sub-step at --rate) and plan.json beside it (the rest posture, each trial's
gait parameters and its sub-step schedule, the seed). The rest posture is the simulator's
for a known code (the one `morphid robot check CODE` gives), or --posture / --posture-from
for a robot whose code is unknown. docs/real-robot.md says how to play it.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
from pathlib import Path

import numpy as np
from morphid.services.cli.errors import UsageError


def _rest_posture(args: argparse.Namespace) -> np.ndarray:
    """The posture every trial starts from, rad: given, read from a recording, or the code's."""
    if args.posture is not None:
        try:
            return np.array([float(v) for v in args.posture.split(",")])
        except ValueError:
            raise UsageError(f"--posture: {args.posture!r} is not 12 comma-separated angles in rad") from None
    if args.posture_from is not None:
        try:
            trial = json.loads(args.posture_from.read_text())["trials"][0]
            return np.asarray(trial["joint_positions"][0], np.float64)
        except (OSError, ValueError, KeyError, IndexError, TypeError) as e:
            raise UsageError(
                f"--posture-from {args.posture_from}: no first joint row in a JSON recording ({e})"
            ) from None
    if args.code is None:
        raise UsageError("give a CODE (its rest posture is the simulator's) or --posture / --posture-from")
    from morphid.services.cli.robot import parse_code, posture_check

    session, result = posture_check(parse_code(args.code), args.posture_seed)
    session.close()
    if result.posture is None:
        raise UsageError(f"{args.code} does not stand ({result.reason}): give --posture to babble it anyway")
    return np.asarray(result.posture.angles)


def cmd_babble(args: argparse.Namespace) -> int:
    from morphid.schemas.babbling import BabblingSettings
    from morphid.schemas.files import write_atomic
    from morphid.schemas.model_inputs import JOINT_NAMES
    from morphid.schemas.world import SUBSTEP_S
    from morphid.workers.babble_plan import babble_plan

    if not 1.0 <= args.rate <= 10_000.0:
        raise UsageError(f"--rate {args.rate}: a control rate between 1 and 10000 Hz")
    try:
        plan = babble_plan(_rest_posture(args), BabblingSettings(trials=args.trials, steps=args.steps), args.seed)
    except ValueError as e:
        raise UsageError(str(e)) from None
    table = io.StringIO()
    writer = csv.writer(table)
    writer.writerow(["trial", "time_s", *JOINT_NAMES])
    for k, trial in enumerate(plan.trials):
        times, angles = trial.at_rate(args.rate)
        writer.writerows([[k, f"{t:.6f}", *(f"{a:.17g}" for a in row)] for t, row in zip(times, angles)])
    described = {
        "code": args.code,
        "seed": plan.seed,
        "rate_hz": args.rate,
        "substep_s": SUBSTEP_S,
        "joints": list(JOINT_NAMES),
        "rest_posture_rad": [float(a) for a in plan.rest_rad],
        "trials": [
            {
                "gait_parameters": trial.gait_parameters.tolist(),
                "schedule_time_s": [k * SUBSTEP_S for k in range(len(trial.targets))],
                "schedule_targets_normalised": trial.targets.tolist(),
            }
            for trial in plan.trials
        ],
    }
    write_atomic(args.out, table.getvalue().encode())
    write_atomic(args.out.with_suffix(".json"), (json.dumps(described, indent=1) + "\n").encode())
    print(f"wrote {args.out} and {args.out.with_suffix('.json')}: {len(plan.trials)} trials at {args.rate:g} Hz")
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "babble", help="the babble plan a robot plays: targets per joint name, with times (CSV, JSON)"
    )
    p.add_argument("code", nargs="?", help="the robot's code, where known: the simulator's rest posture for it")
    p.add_argument("-o", "--out", type=Path, required=True, help="plan.csv (plan.json is written beside it)")
    p.add_argument("--rate", type=float, default=100.0, help="the servos' control rate, Hz")
    p.add_argument("--trials", type=int, default=1, help="trials, each from the rest posture")
    p.add_argument("--steps", type=int, default=10, help="gait cycles per trial (16 sub-steps each)")
    p.add_argument("--seed", type=int, default=0, help="the gait's draws (the same seed plays the same plan)")
    p.add_argument("--posture", help="an unknown robot's rest posture: 12 angles in rad, leg1_joint1 .. leg4_joint3")
    p.add_argument(
        "--posture-from", type=Path, help="an unknown robot's rest posture: a JSON recording's first joint row"
    )
    p.add_argument(
        "--posture-seed", type=int, default=0, help="a known code's rest-posture search (robot check's --seed)"
    )
    p.set_defaults(func=cmd_babble)
