"""`morphid demo`: the pipeline on embedded defaults."""

from __future__ import annotations

import argparse
from pathlib import Path


def cmd_demo(args: argparse.Namespace) -> int:
    from morphid.services.demo import run_demo

    run_demo(args.home, args.robots, args.epochs, args.seed)
    return 0


DEMO_ROBOTS = 400  # 2 trials each: about 9 of the demo's 13 minutes on 2 cores are their physics
DEMO_EPOCHS = 60
DEMO_MINUTES = 13  # the whole demo on 2 cores with the defaults: ~9 min of generation, ~4 of the rest (docs/results.md)


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser(
        "demo",
        help=f"run the whole pipeline on embedded defaults (about {DEMO_MINUTES} minutes on 2 cores)",
        description=f"Generate a dataset, train a classifier, evaluate it and ask the predict and "
        f"identify endpoints about held-out robots, on a coordinator started in this "
        f"process: about {DEMO_MINUTES} minutes on 2 cores with the defaults, most of "
        f"them the robots' physics (the time grows with --robots). A dataset made by an "
        f"earlier run with the same --robots and --seed is reused.",
    )
    p.add_argument("--home", type=Path, default=Path(".morphid-demo"), help="home folder of the demo's coordinator")
    p.add_argument(
        "--robots", type=int, default=DEMO_ROBOTS, help="robots to generate, 2 trials each (a fifth are held out)"
    )
    p.add_argument(
        "--epochs", type=int, default=DEMO_EPOCHS, help="training epochs at most; early stopping may end sooner"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the dataset (and of its reuse)")
    p.set_defaults(func=cmd_demo)
