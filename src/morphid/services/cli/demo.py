"""`morphid demo`: the pipeline on embedded defaults."""

from __future__ import annotations

import argparse
from pathlib import Path


def cmd_demo(args: argparse.Namespace) -> int:
    from morphid.services.demo import run_demo

    run_demo(args.home, args.robots, args.seed)
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("demo", help="run the pipeline on embedded defaults")
    p.add_argument("--home", type=Path, default=Path(".morphid-demo"))
    p.add_argument("--robots", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_demo)
