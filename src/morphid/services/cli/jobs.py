"""`morphid serve` and `morphid jobs {submit,list,show,cancel}`."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path

from morphid.services.cli.errors import UsageError

DEFAULT_SERVER = "http://127.0.0.1:8000"


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from morphid.services.app import create_app
    from morphid.services.settings import Settings

    overrides = {k: v for k, v in {"home": args.home, "host": args.host, "port": args.port, "ray_address": args.ray_address}.items() if v is not None}
    settings = Settings(**overrides)
    signal.signal(signal.SIGTERM, _exit_cleanly)
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="info")
    return 0


def _exit_cleanly(signum: int, frame: object) -> None:
    """SIGTERM (what Docker, Kubernetes and systemd send) outside uvicorn's own handler:
    before it starts, or when it re-raises the signal after draining. Exit 0, as Ctrl+C does."""
    raise SystemExit(0)


def _client(args: argparse.Namespace):
    from morphid.services.client import Client

    return Client(args.server, args.token)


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


def wait_with_bar(client, job: dict) -> dict:
    """Poll a job to its end with a progress bar of robots done."""
    from tqdm import tqdm

    with tqdm(total=job["progress"]["robots_total"] or None, unit="robot", file=sys.stderr, desc=job["kind"]) as bar:
        def update(view: dict) -> None:
            progress = view["progress"]
            bar.total = progress["robots_total"] or bar.total
            bar.update(progress["robots_done"] - bar.n)
            bar.set_postfix(state=view["state"], shards=f"{progress['shards_done']}/{progress['shards_total']}")

        return client.wait(job["id"], update)


def _print(view: dict) -> None:
    print(json.dumps(view, indent=2))
    if view.get("kind") == "identify" and view.get("state") == "succeeded" and view.get("result"):
        result, m = view["result"], view["result"]["metrics"]
        print(f"identified {result['robots']} robots of {result['dataset_id']}: exact {m['exact_rate']:.3f}, "
              f"Tot-Acc {m['tot_acc']:.3f}, certified {m['certified_rate']:.3f} ({m['wrong_certified']} wrong), "
              f"p50 {m['seconds_p50']:.2f} CPU s; results in <home>/{result['results']}", file=sys.stderr)


def _run(call) -> int:
    from morphid.services.client import ApiError

    try:
        return call()
    except ApiError as e:
        raise UsageError(str(e)) from None


def cmd_submit(args: argparse.Namespace) -> int:
    def call() -> int:
        client = _client(args)
        job = client.submit(_spec(args.spec), args.idempotency_key)
        if args.wait:
            job = wait_with_bar(client, job)
        _print(job)
        return 0 if job["state"] != "failed" else 1

    return _run(call)


def cmd_list(args: argparse.Namespace) -> int:
    def call() -> int:
        page = _client(args).jobs(args.state, args.limit, args.cursor)
        if not page["jobs"]:
            print(f"no {args.state + ' ' if args.state else ''}jobs on {args.server}", file=sys.stderr)
        for job in page["jobs"]:
            p = job["progress"]
            print(f"{job['id']}  {job['kind']:<8} {job['state']:<9} robots {p['robots_done']}/{p['robots_total']}  {job['created_at']}")
        if page["next_cursor"]:
            print(f"more: --cursor {page['next_cursor']}")
        return 0

    return _run(call)


def cmd_show(args: argparse.Namespace) -> int:
    def call() -> int:
        client = _client(args)
        job = client.job(args.job_id)
        _print(wait_with_bar(client, job) if args.wait else job)
        return 0

    return _run(call)


def cmd_cancel(args: argparse.Namespace) -> int:
    return _run(lambda: _print(_client(args).cancel(args.job_id)) or 0)


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("serve", help="run the coordinator (REST API, job queue, dispatcher)")
    p.add_argument("--home", type=Path, help="MORPHID_HOME: datasets, models, job database")
    p.add_argument("--host", help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, help="port (default 8000)")
    p.add_argument("--ray-address", help="join this Ray cluster (default: start a local Ray)")
    p.set_defaults(func=cmd_serve)

    jobs = commands.add_parser("jobs", help="submit and follow jobs on a coordinator")
    jobs.add_argument("--server", default=os.environ.get("MORPHID_SERVER", DEFAULT_SERVER))
    jobs.add_argument("--token", default=os.environ.get("MORPHID_API_TOKEN"))
    verbs = jobs.add_subparsers(dest="jobs_command", required=True)
    p = verbs.add_parser("submit", help="submit a job spec (inline JSON, a file, or - for stdin)")
    p.add_argument("spec")
    p.add_argument("--idempotency-key")
    p.add_argument("--wait", action="store_true", help="show a progress bar until the job ends")
    p.set_defaults(func=cmd_submit)
    p = verbs.add_parser("list", help="list jobs, newest first")
    p.add_argument("--state", choices=["queued", "running", "succeeded", "failed", "cancelled"])
    p.add_argument("--limit", type=int, default=50)
    p.add_argument("--cursor")
    p.set_defaults(func=cmd_list)
    p = verbs.add_parser("show", help="show one job")
    p.add_argument("job_id")
    p.add_argument("--wait", action="store_true")
    p.set_defaults(func=cmd_show)
    p = verbs.add_parser("cancel", help="cancel a job")
    p.add_argument("job_id")
    p.set_defaults(func=cmd_cancel)
