"""The `morphid` command line. User errors exit with code 2 and one line on stderr."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Callable, Sequence

from morphid import __version__
from morphid.schemas.constants import DEFAULT_STEPS, DEFAULT_TRIALS
from morphid.schemas.generation import DEFAULT_SHARD_SIZE
from morphid.schemas.morphology import InvalidCodeError, RobotCode


class UsageError(Exception):
    """A mistake in what the user asked for; reported as one line, exit code 2."""


def _code(text: str) -> RobotCode:
    try:
        return RobotCode.parse(text)
    except InvalidCodeError as e:
        raise UsageError(f"invalid code: {e}") from None


def _posture_json(result) -> dict:
    from morphid.workers.urdf import joint_names

    out = {"code": str(result.code), "accepted": result.accepted, "reason": result.reason,
           "simulated_postures": result.simulated, "seconds": round(result.seconds, 4)}
    if result.posture is not None:
        out["rest_posture_rad"] = dict(zip(joint_names(), (round(a, 6) for a in result.posture.angles)))
        out["base_position_m"] = [round(v, 6) for v in result.posture.base_position]
        out["base_orientation_xyzw"] = [round(v, 6) for v in result.posture.base_orientation]
    return out


def cmd_robot_urdf(args: argparse.Namespace) -> int:
    from morphid.workers.urdf import write_urdf

    print(write_urdf(_code(args.code), args.out))
    return 0


def _check(code: RobotCode, seed: int):
    from morphid.schemas.seeding import Purpose, rng_for
    from morphid.workers.posture import find_rest_posture
    from morphid.workers.sim import PhysicsSession

    session = PhysicsSession()
    return session, find_rest_posture(session, code, rng_for(seed, Purpose.SAMPLING, 0, 0))


def cmd_robot_check(args: argparse.Namespace) -> int:
    code = _code(args.code)
    session, result = _check(code, args.seed)
    session.close()
    print(json.dumps(_posture_json(result), indent=2))
    return 0 if result.accepted else 1


def cmd_robot_sample(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from morphid.workers.sampling import filtered_draws
    from morphid.workers.sim import PhysicsSession

    if args.n < 1:
        raise UsageError(f"-n must be at least 1, got {args.n}")
    accepted = drawn = 0
    with PhysicsSession() as session, tqdm(total=args.n, unit="robot", file=sys.stderr, disable=args.quiet) as bar:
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


def cmd_robot_render(args: argparse.Namespace) -> int:
    from morphid.workers.render import render, save_png

    code = _code(args.code)
    session, result = _check(code, args.seed)
    if not result.accepted:
        print(f"{code}: rejected by the validity filter ({result.reason}); nothing rendered", file=sys.stderr)
        session.close()
        return 1
    image = render(session.load(code), result.posture, args.width, args.height)
    session.close()
    print(save_png(image, args.out))
    return 0


def _validation_message(error) -> str:
    """A pydantic ValidationError as one line naming each offending field."""
    return "; ".join(f"{'.'.join(map(str, e['loc'])) or 'spec'}: {e['msg']}" for e in error.errors())


def _generate_spec(args: argparse.Namespace):
    from pydantic import ValidationError

    from morphid.schemas.generation import GenerateSpec

    try:
        return GenerateSpec(robots=args.robots, seed=args.seed, shard_size=args.shard_size,
                            babbling={"trials": args.trials, "steps": args.steps})
    except ValidationError as e:
        raise UsageError(_validation_message(e)) from None


def cmd_generate(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from morphid.schemas.dataset_format import validate_dataset_id
    from morphid.workers.generate import DatasetExistsError, run_generation

    spec = _generate_spec(args)
    out = args.out.resolve()
    try:
        dataset_id = validate_dataset_id(args.id or out.name)
    except ValueError as e:
        raise UsageError(str(e)) from None
    with tqdm(total=spec.robots, unit="robot", file=sys.stderr) as bar:
        def progress(p) -> None:
            bar.update(p.robots_done - bar.n)
            bar.set_postfix(shards=f"{p.shards_done}/{p.shards_total}", rate=f"{p.robots_per_s:.2f}/s")

        try:
            info = run_generation(spec, str(out), dataset_id, args.ray_address, args.workers, progress)
        except DatasetExistsError as e:
            raise UsageError(str(e)) from None
    megabytes = sum(s.bytes for s in info.shards) / 1e6
    rejected = ", ".join(f"{k} {v}" for k, v in sorted(info.counts.rejected.items())) or "none"
    print(f"{info.dataset_id}: {info.counts.robots} robots accepted, {info.counts.trials} trials; "
          f"rejected: {rejected}; dropped for falls: {info.counts.dropped_for_falls}; "
          f"{megabytes:.1f} MB in {len(info.shards)} shards at {out}")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from morphid.services.demo import run_demo

    run_demo(args.home, args.robots, args.seed)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="morphid", description=__doc__)
    parser.add_argument("--version", action="version", version=f"morphid {__version__}")
    top = parser.add_subparsers(dest="command", required=True)

    robot = top.add_parser("robot", help="the robot family: URDFs, validity, renders").add_subparsers(dest="robot_command", required=True)
    p = robot.add_parser("urdf", help="write the URDF of a code")
    p.add_argument("code")
    p.add_argument("-o", "--out", type=Path, default=Path("."), help="output folder")
    p.set_defaults(func=cmd_robot_urdf)
    p = robot.add_parser("check", help="run the validity filter; exit 0 valid, 1 rejected, 2 bad code")
    p.add_argument("code")
    p.add_argument("--seed", type=int, default=0, help="seed of the posture search")
    p.set_defaults(func=cmd_robot_check)
    p = robot.add_parser("sample", help="draw valid robots with rest postures, as JSON lines")
    p.add_argument("-n", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_robot_sample)
    p = robot.add_parser("render", help="render the robot standing in its rest posture (PNG)")
    p.add_argument("code")
    p.add_argument("-o", "--out", type=Path, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.set_defaults(func=cmd_robot_render)

    p = top.add_parser("generate", help="generate a dataset on Ray: sample, babble, write Parquet shards")
    p.add_argument("--robots", type=int, required=True, help="robots in the dataset")
    p.add_argument("--trials", type=int, default=DEFAULT_TRIALS, help="babbling trials per robot")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="gait cycles per trial")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--shard-size", type=int, default=DEFAULT_SHARD_SIZE, help="robots per shard")
    p.add_argument("--out", type=Path, required=True, help="dataset folder (must not hold a dataset yet)")
    p.add_argument("--id", help="dataset id (default: the folder name)")
    p.add_argument("--workers", type=int, help="CPUs of the local Ray (default: all)")
    p.add_argument("--ray-address", default=None, help="join this Ray cluster (default: RAY_ADDRESS or local)")
    p.set_defaults(func=cmd_generate)

    p = top.add_parser("demo", help="run the pipeline on embedded defaults")
    p.add_argument("--home", type=Path, default=Path(".morphid-demo"))
    p.add_argument("--robots", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    handler: Callable[[argparse.Namespace], int] = args.func
    try:
        return handler(args)
    except UsageError as e:
        print(f"morphid: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
