"""The `morphid` command line. User errors exit with code 2 and one line on stderr.

Each command group lives in its own module with a `register(subparsers)` function.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from morphid.schemas.version import __version__
from morphid.services.cli import babble, demo, generate, identify, jobs, logs, predict, robot, train
from morphid.services.cli.errors import UsageError

COMMAND_GROUPS = (robot, babble, generate, jobs, train, predict, identify, logs, demo)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help texts followed by their defaults, except where the help names its default
    already or the default is None or False (for None, the help says what happens)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False or "default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """The parser of morphid and of each of its commands (subparsers take their parent's class)."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="morphid", description="Identify a reconfigurable quadruped from its motion.")
    parser.add_argument("--version", action="version", version=f"morphid {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    for group in COMMAND_GROUPS:
        group.register(commands)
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
