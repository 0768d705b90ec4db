"""Schemathesis (every check) against a real `morphid serve` with a token set.

    .venv/bin/python bench/schemathesis_run.py [--max-examples 5] [--seed 1] [--max-time 500]

The server runs with its own local Ray (2 CPUs) and small job limits (4 robots, 2 trials,
2 steps), so the jobs the fuzzer manages to queue stay cheap; render slots are the
default 2. Schemathesis reads /openapi.json and runs its examples, coverage, fuzzing and
stateful phases on every operation (fuzzing and stateful repeat until --max-time is
spent), with all its checks on every response. Prints schemathesis' own summary (cases,
failures by check), then how many responses of the server were 5xx and whether it logged
a traceback; the full report is kept with --out.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.server import Server

TOKEN = "schemathesis-token"
SCHEMATHESIS = str(Path(sys.executable).parent / "schemathesis")
STATUS = re.compile(r'HTTP/1\.1" (5\d\d) ')  # uvicorn's access log: "GET /path HTTP/1.1" 500 Internal Server Error


def run(url: str, args: argparse.Namespace) -> tuple[str, float]:
    """Schemathesis' output and wall time."""
    command = [
        SCHEMATHESIS,
        "run",
        f"{url}/openapi.json",
        "--checks",
        "all",
        "-H",
        f"Authorization: Bearer {TOKEN}",
        "--max-examples",
        str(args.max_examples),
        "--seed",
        str(args.seed),
        "--workers",
        "1",
        "--max-time",
        str(args.max_time),
        "--request-timeout",
        "120",
        "--no-color",
    ]
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    return done.stdout + done.stderr, time.perf_counter() - start


def summary(output: str) -> str:
    """Schemathesis' SUMMARY section: operations, phases, failures by check, test cases."""
    return output[output.rindex("SUMMARY") :].split("\n", 1)[1] if "SUMMARY" in output else output[-3000:]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--max-examples", type=int, default=5, help="per operation and phase")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--max-time", type=int, default=500, help="seconds, the whole run")
    parser.add_argument("--out", type=Path, help="write schemathesis' full report here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        home = Path(tmp) / "home"
        server = Server(
            home,
            MORPHID_API_TOKEN=TOKEN,
            MORPHID_MAX_ROBOTS_PER_JOB="4",
            MORPHID_MAX_TRIALS_PER_ROBOT="2",
            MORPHID_MAX_STEPS_PER_TRIAL="2",
        ).start()
        try:
            output, wall = run(server.url, args)
        finally:
            server.stop()
        log = (home / f"server-{server.port}.log").read_text()
    if args.out is not None:
        args.out.write_text(output)
    print(f"schemathesis, all checks, {args.max_examples} examples per operation, seed {args.seed}, {wall:.0f} s:")
    print(summary(output).rstrip())
    statuses = STATUS.findall(log)
    print(
        f"server: {statuses.count('500')} responses 500, {statuses.count('503')} responses 503 (renders busy, "
        f"documented), {log.count('Traceback')} tracebacks logged"
    )


if __name__ == "__main__":
    main()
