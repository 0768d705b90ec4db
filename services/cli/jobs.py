"""`morphid serve` and `morphid jobs {submit,list,show,cancel,retry}`."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from morphid.services.cli import remote
from morphid.services.cli.errors import UsageError
from morphid.services.cli.job_summary import job_summary
from morphid.services.console import wait_with_bar

if TYPE_CHECKING:
    from morphid.services.client import Client


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn
    from morphid.services.app import create_app
    from morphid.services.settings import Settings

    overrides = {
        k: v
        for k, v in {"home": args.home, "host": args.host, "port": args.port, "ray_address": args.ray_address}.items()
        if v is not None
    }
    settings = Settings(**overrides)
    signal.signal(signal.SIGTERM, _exit_cleanly)
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="info")
    return 0


def _exit_cleanly(signum: int, frame: object) -> None:
    """SIGTERM (what Docker, Kubernetes and systemd send) outside uvicorn's own handler:
    before it starts, or when it re-raises the signal after draining. Exit 0, as Ctrl+C does."""
    raise SystemExit(0)


def _spec(text: str) -> dict:
    """A job spec given inline as JSON, or as the path of a JSON file ('-' for stdin)."""
    if text == "-":
        text = sys.stdin.read()
    elif not text.lstrip().startswith("{"):
        path = Path(text)
        if not path.is_file():
            raise UsageError(f"spec {text!r} is neither inline JSON nor a file")
        text = path.read_text()
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise UsageError(f"spec is not valid JSON: {e}") from None


def _print(view: dict, args: argparse.Namespace) -> None:
    print(json.dumps(view, indent=2) if args.json else job_summary(view))


def _run(call) -> int:
    from morphid.services.client import ApiError

    try:
        return call()
    except ApiError as e:
        raise UsageError(str(e)) from None


def _follow(args: argparse.Namespace, start: Callable[[Client], dict]) -> int:
    """Print the job `start` returns, after following it to its end with --wait; exit 1
    when it failed."""

    def call() -> int:
        client = remote.client(args)
        job = start(client)
        if args.wait:
            job = wait_with_bar(client, job)
        _print(job, args)
        return 0 if job["state"] != "failed" else 1

    return _run(call)


def cmd_submit(args: argparse.Namespace) -> int:
    return _follow(args, lambda client: client.submit(_spec(args.spec), args.idempotency_key))


def cmd_list(args: argparse.Namespace) -> int:
    def call() -> int:
        page = remote.client(args).jobs(args.state, args.limit, args.cursor)
        if not page["jobs"]:
            print(f"no {args.state + ' ' if args.state else ''}jobs on {remote.server_url(args)}", file=sys.stderr)
        for job in page["jobs"]:
            p = job["progress"]
            print(
                f"{job['id']}  {job['kind']:<8} {job['state']:<9} robots {p['robots_done']}/{p['robots_total']}  {job['created_at']}"
            )
        if page["next_cursor"]:
            print(f"more: --cursor {page['next_cursor']}")
        return 0

    return _run(call)


def cmd_show(args: argparse.Namespace) -> int:
    return _follow(args, lambda client: client.job(args.job_id))


def cmd_cancel(args: argparse.Namespace) -> int:
    return _run(lambda: _print(remote.client(args).cancel(args.job_id), args) or 0)


def cmd_retry(args: argparse.Namespace) -> int:
    return _follow(args, lambda client: client.retry(args.job_id))


JOB_KINDS = "sample, rollout, generate, train or identify"


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("serve", help="run the coordinator (REST API, job queue, dispatcher)")
    p.add_argument(
        "--home", type=Path, help="MORPHID_HOME: datasets, models, job database (default: $MORPHID_HOME or ~/.morphid)"
    )
    p.add_argument("--host", help="bind address (default: $MORPHID_HOST or 127.0.0.1)")
    p.add_argument("--port", type=int, help="port (default: $MORPHID_PORT or 8000)")
    p.add_argument(
        "--ray-address", help="join this Ray cluster (default: $MORPHID_RAY_ADDRESS, else start a local Ray)"
    )
    p.set_defaults(func=cmd_serve)

    jobs = commands.add_parser("jobs", help="submit and follow jobs on a coordinator")
    remote.add_server_arguments(
        jobs, f"the coordinator's URL (default: ${remote.SERVER_ENV} or {remote.DEFAULT_SERVER})"
    )
    verbs = jobs.add_subparsers(dest="jobs_command", required=True)
    p = verbs.add_parser("submit", help="submit a job spec (inline JSON, a file, or - for stdin)")
    p.add_argument(
        "spec",
        help=f'the job as JSON, e.g. \'{{"kind": "generate", "robots": 50}}\', or a file holding '
        f"it, or - to read stdin; kind is {JOB_KINDS} (the fields: GET /docs on the coordinator)",
    )
    p.add_argument(
        "--idempotency-key",
        help="submitting again with the same key and body returns the first job "
        "instead of a second one (a retry after a lost answer); with another body it is refused",
    )
    p.add_argument("--wait", action="store_true", help="show a progress bar until the job ends")
    p.add_argument("--json", action="store_true", help="print the job's whole JSON view, not a summary")
    p.set_defaults(func=cmd_submit)
    p = verbs.add_parser("list", help="list jobs, newest first")
    p.add_argument(
        "--state", choices=["queued", "running", "succeeded", "failed", "cancelled"], help="only jobs in this state"
    )
    p.add_argument("--limit", type=int, default=50, help="jobs per page")
    p.add_argument("--cursor", help="the page after the one that printed it")
    p.set_defaults(func=cmd_list)
    _job_verb(verbs, "show", "show one job", cmd_show, wait=True)
    _job_verb(verbs, "cancel", "cancel a job", cmd_cancel, wait=False)
    _job_verb(
        verbs, "retry", "run a failed job again: its done shards are kept, only the rest run", cmd_retry, wait=True
    )


def _job_verb(verbs: argparse._SubParsersAction, name: str, help: str, func: Callable, *, wait: bool) -> None:
    """A verb on one existing job, printing its view."""
    p = verbs.add_parser(name, help=help)
    p.add_argument("job_id", help="the id submit printed")
    if wait:
        p.add_argument("--wait", action="store_true", help="show a progress bar until the job ends")
    p.add_argument("--json", action="store_true", help="print the job's whole JSON view, not a summary")
    p.set_defaults(func=func)
