"""`morphid robot ...`: URDFs, the validity filter, samples and renders."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from morphid.schemas.morphology import InvalidCodeError, RobotCode
from morphid.services.cli.errors import UsageError


def parse_code(text: str) -> RobotCode:
    try:
        return RobotCode.parse(text)
    except InvalidCodeError as e:
        raise UsageError(f"invalid code: {e}") from None


def _posture_json(result) -> dict:
    from morphid.schemas.model_inputs import JOINT_NAMES

    out = {
        "code": str(result.code),
        "accepted": result.accepted,
        "reason": result.reason,
        "simulated_postures": result.simulated,
        "seconds": round(result.seconds, 4),
    }
    if result.posture is not None:
        out["rest_posture_rad"] = dict(zip(JOINT_NAMES, (round(a, 6) for a in result.posture.angles)))
        out["base_position_m"] = [round(v, 6) for v in result.posture.base_position]
        out["base_orientation_xyzw"] = [round(v, 6) for v in result.posture.base_orientation]
    return out


def cmd_robot_urdf(args: argparse.Namespace) -> int:
    from morphid.workers.urdf import write_urdf

    print(write_urdf(parse_code(args.code), args.out))
    return 0


def posture_check(code: RobotCode, seed: int):
    from morphid.schemas.seeding import Purpose, rng_for
    from morphid.workers.posture import find_rest_posture
    from morphid.workers.sim import PhysicsSession

    session = PhysicsSession()
    return session, find_rest_posture(session, code, rng_for(seed, Purpose.SAMPLING, 0, 0))


def cmd_robot_check(args: argparse.Namespace) -> int:
    code = parse_code(args.code)
    session, result = posture_check(code, args.seed)
    session.close()
    print(json.dumps(_posture_json(result), indent=2))
    return 0 if result.accepted else 1


def cmd_robot_sample(args: argparse.Namespace) -> int:
    from morphid.services.console import progress_bar
    from morphid.workers.sampling import filtered_draws
    from morphid.workers.sim import PhysicsSession

    if args.n < 1:
        raise UsageError(f"-n must be at least 1, got {args.n}")
    accepted = drawn = 0
    with PhysicsSession() as session, progress_bar(args.n, "robots", "sample", disable=args.quiet) as bar:
        for _, result in filtered_draws(session, args.seed):
            drawn += 1
            if result.accepted:
                accepted += 1
                print(json.dumps(_posture_json(result)), flush=True)
                bar.update(1)
            bar.set_postfix(acceptance=f"{accepted / drawn:.0%}")
            if accepted == args.n:
                break
    return 0


def stored_posture(code: RobotCode, dataset: Path):
    """The rest posture a dataset stores for its robot `code`; UsageError where it has none."""
    from morphid.schemas.dataset_layout import NotADatasetError
    from morphid.services.recordings import stored_postures
    from morphid.trainer.dataset import Dataset

    try:
        postures = stored_postures(Dataset.open(dataset))
    except NotADatasetError as e:
        raise UsageError(str(e)) from None
    if str(code) not in postures:
        raise UsageError(f"{code} is not a robot of the dataset {dataset}")
    return postures[str(code)]


def cmd_robot_render(args: argparse.Namespace) -> int:
    from morphid.workers.render import render, save_png
    from morphid.workers.sim import PhysicsSession

    code = parse_code(args.code)
    if args.dataset is not None:
        posture, session = stored_posture(code, args.dataset), PhysicsSession()
    else:
        session, result = posture_check(code, args.seed)
        if not result.accepted:
            print(f"{code}: rejected by the validity filter ({result.reason}); nothing rendered", file=sys.stderr)
            session.close()
            return 1
        posture = result.posture
    image = render(session.load(code), posture, args.width, args.height)
    session.close()
    print(save_png(image, args.out))
    return 0


CODE_HELP = (
    "the robot's configuration code: 16 integers f1_a1_a2_a3_f2_b1_b2_b3_f3_c1_c2_c3_f4_d1_d2_d3, one group "
    "per leg of its face (0-19) and 3 joint codes (0-11), e.g. 10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1"
)
SEED_HELP = "seed of the rest-posture search (the same seed gives the same posture)"


def register(commands: argparse._SubParsersAction) -> None:
    robot = commands.add_parser("robot", help="the robot family: URDFs, validity, renders").add_subparsers(
        dest="robot_command", required=True
    )
    p = robot.add_parser("urdf", help="write the URDF of a code")
    p.add_argument("code", help=CODE_HELP)
    p.add_argument("-o", "--out", type=Path, default=Path("."), help="output folder")
    p.set_defaults(func=cmd_robot_urdf)
    p = robot.add_parser("check", help="run the validity filter; exit 0 valid, 1 rejected, 2 bad code")
    p.add_argument("code", help=CODE_HELP)
    p.add_argument("--seed", type=int, default=0, help=SEED_HELP)
    p.set_defaults(func=cmd_robot_check)
    p = robot.add_parser("sample", help="draw valid robots with rest postures, as JSON lines")
    p.add_argument(
        "-n", type=int, default=10, help="valid robots to print (draws go on until that many pass the filter)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the draws (the same seed gives the same robots)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_robot_sample)
    p = robot.add_parser("render", help="render the robot standing in its rest posture (PNG)")
    p.add_argument("code", help=CODE_HELP)
    p.add_argument("-o", "--out", type=Path, required=True, help="the PNG file to write")
    p.add_argument("--seed", type=int, default=0, help=SEED_HELP)
    p.add_argument(
        "--dataset", type=Path, help="a dataset of the robot's: render the rest posture it stores (no search)"
    )
    p.add_argument("--width", type=int, default=640, help="image width, pixels")
    p.add_argument("--height", type=int, default=480, help="image height, pixels")
    p.set_defaults(func=cmd_robot_render)
