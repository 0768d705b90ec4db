"""`morphid demo`: the pipeline on embedded defaults."""

from __future__ import annotations

import argparse
from pathlib import Path


def cmd_demo(args: argparse.Namespace) -> int:
    from morphid.services.demo import run_demo

    run_demo(args.home, args.robots, args.epochs, args.seed)
    return 0


DEMO_ROBOTS = 400  # 2 trials each: about 10 minutes of physics on 2 cores
DEMO_EPOCHS = 60


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("demo", help="run the whole pipeline on embedded defaults (about 11 minutes on 2 cores)")
    p.add_argument("--home", type=Path, default=Path(".morphid-demo"), help="home folder of the demo's coordinator")
    p.add_argument("--robots", type=int, default=DEMO_ROBOTS, help=f"robots to generate (default {DEMO_ROBOTS})")
    p.add_argument("--epochs", type=int, default=DEMO_EPOCHS, help=f"at most, early stopping may end sooner (default {DEMO_EPOCHS})")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_demo)
