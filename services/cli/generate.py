"""`morphid generate`: a dataset on Ray, with a progress bar and a one-line summary."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from morphid.schemas.constants import DEFAULT_STEPS, DEFAULT_TRIALS
from morphid.schemas.generation import DEFAULT_SHARD_SIZE
from morphid.services.cli.errors import UsageError, validation_message

# --friction sets both frictions; each flag names DynamicsRanges fields, which it fixes
WORLD_FLAGS = {
    "friction": ("ground_friction", "foot_friction"),
    "mass_scale": ("mass_scale",),
    "motor_force": ("motor_force",),
    "motor_speed": ("motor_speed",),
}


def _factor_range(flag: str, text: str) -> dict[str, float]:
    from morphid.schemas.world import FactorRange

    try:
        return FactorRange.parse_fields(text)
    except ValueError:
        raise UsageError(f"--{flag.replace('_', '-')}: {text!r} is not a factor or a range low:high") from None


def _world(args: argparse.Namespace) -> dict | None:
    """The world ranges of --world FILE and the range flags (which override the file's)."""
    world = None
    if args.world is not None:
        try:
            world = json.loads(args.world.read_text())
        except (OSError, ValueError) as e:
            raise UsageError(f"--world: {args.world} is not a readable JSON file: {e}") from None
        if not isinstance(world, dict):
            raise UsageError(f"--world: {args.world} must hold a JSON object of DynamicsRanges fields")
    for flag, fields in WORLD_FLAGS.items():
        text = getattr(args, flag)
        if text is not None:
            world = (world or {}) | {name: _factor_range(flag, text) for name in fields}
    return world


def _generate_spec(args: argparse.Namespace):
    from morphid.schemas.generation import GenerateSpec
    from pydantic import ValidationError

    try:
        return GenerateSpec(
            robots=args.robots,
            seed=args.seed,
            shard_size=args.shard_size,
            babbling={"trials": args.trials, "steps": args.steps},
            world=_world(args),
        )
    except ValidationError as e:
        raise UsageError(validation_message(e)) from None


def cmd_generate(args: argparse.Namespace) -> int:
    from morphid.schemas.dataset_format import validate_dataset_id
    from morphid.services.console import progress_bar
    from morphid.workers.generate import DatasetExistsError, refuse_existing, run_generation

    spec = _generate_spec(args)
    out = args.out.resolve()
    try:
        dataset_id = validate_dataset_id(args.id or out.name)
    except ValueError as e:
        raise UsageError(str(e)) from None
    try:
        refuse_existing(str(out))  # before the bar and Ray's start, so the refusal comes alone
        with progress_bar(spec.robots, "robots", "generate (starting Ray)") as bar:

            def progress(p) -> None:
                bar.set_description("generate", refresh=False)
                bar.update(p.robots_done - bar.n)
                bar.set_postfix(shards=f"{p.shards_done}/{p.shards_total}", rate=f"{p.robots_per_s:.2f} robots/s")

            info = run_generation(spec, str(out), dataset_id, args.ray_address, args.workers, progress)
    except DatasetExistsError as e:
        raise UsageError(str(e)) from None
    megabytes = sum(s.bytes for s in info.shards) / 1e6
    rejected = ", ".join(f"{k} {v}" for k, v in sorted(info.counts.rejected.items())) or "none"
    print(
        f"{info.dataset_id}: {info.counts.robots} robots accepted, {info.counts.trials} trials; "
        f"rejected: {rejected}; dropped for falls: {info.counts.dropped_for_falls}; "
        f"{megabytes:.1f} MB in {len(info.shards)} shards at {out}"
    )
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("generate", help="generate a dataset on Ray: sample, babble, write Parquet shards")
    p.add_argument("--robots", type=int, required=True, help="robots in the dataset")
    p.add_argument("--trials", type=int, default=DEFAULT_TRIALS, help="babbling trials per robot")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="gait cycles per trial")
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the robots and their babbling (the same seed gives the same bytes)"
    )
    p.add_argument("--shard-size", type=int, default=DEFAULT_SHARD_SIZE, help="robots per shard")
    for flag, fields in WORLD_FLAGS.items():
        p.add_argument(
            f"--{flag.replace('_', '-')}",
            metavar="LOW:HIGH",
            help=f"randomise the world: each robot draws its {' and '.join(fields)} factor(s) uniformly "
            "from this range (one number fixes it; default: the spec's fixed world)",
        )
    p.add_argument(
        "--world", type=Path, help="randomise the world from a JSON file of DynamicsRanges (flags override it)"
    )
    p.add_argument("--out", type=Path, required=True, help="dataset folder (must not hold a dataset yet)")
    p.add_argument("--id", help="dataset id (default: the folder name)")
    p.add_argument("--workers", type=int, help="CPUs of the local Ray (default: all)")
    p.add_argument(
        "--ray-address", default=None, help="join this Ray cluster (default: $RAY_ADDRESS, else a local Ray)"
    )
    p.set_defaults(func=cmd_generate)
