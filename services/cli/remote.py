"""How a command names a coordinator: --server and --token, defaulting to the environment.

The defaults are read when the command runs, not when the parser is built, so that
`--help` never prints a token.
"""

from __future__ import annotations

import argparse
import os

from morphid.services.client import Client

SERVER_ENV = "MORPHID_SERVER"
TOKEN_ENV = "MORPHID_API_TOKEN"
DEFAULT_SERVER = "http://127.0.0.1:8000"


def add_server_arguments(parser: argparse.ArgumentParser, server_help: str) -> None:
    parser.add_argument("--server", help=server_help)
    parser.add_argument("--token", help=f"bearer token, needed when the coordinator sets one (default: ${TOKEN_ENV})")


def server_url(args: argparse.Namespace) -> str:
    return args.server or os.environ.get(SERVER_ENV) or DEFAULT_SERVER


def client(args: argparse.Namespace) -> Client:
    return Client(server_url(args), args.token or os.environ.get(TOKEN_ENV))
