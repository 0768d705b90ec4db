"""A real coordinator (uvicorn, its own local Ray, SQLite) with the stand-in rollout, that
logs what each dispatcher tick cost. Started by bench/scale.py as a subprocess:

    python bench/scale_coordinator.py --home DIR --port N --log TICKS.jsonl

Only the physics is replaced (the generate handler's submit_shard, patched here, not through a
production hook). Each line of the log is one tick: wall and thread-CPU seconds, the SQL
statements it ran, the ORM rows it loaded, the SQLite VM steps (thousands) they took, and
the shards done when it ended; plus one line per planned job and per commit.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

import uvicorn
from sqlalchemy import event, func, select
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from morphid.services import dispatcher as dispatcher_module
from morphid.services.app import create_app
from morphid.services.jobs import dataset_kinds
from morphid.services.jobs import generate as generate_kind
from morphid.services.settings import Settings
from morphid.services.store import ShardRow

from bench.standin import standin_submit

VM_STEPS_PER_CALL = 1000  # SQLite calls the progress handler every this many VM instructions


class TickCounters:
    """What the dispatcher thread asked of the database since the last reset (other
    threads, the API's, are not counted)."""

    def __init__(self) -> None:
        self.thread: threading.Thread | None = None
        self.statements = self.rows = self.vm_kilosteps = 0

    def mine(self) -> bool:
        return threading.current_thread() is self.thread

    def reset(self) -> None:
        self.statements = self.rows = self.vm_kilosteps = 0


def instrument(counters: TickCounters, log_path: Path) -> None:
    @event.listens_for(Engine, "connect")
    def _progress(dbapi_connection, _record) -> None:
        def step() -> int:
            if counters.mine():
                counters.vm_kilosteps += 1
            return 0

        dbapi_connection.set_progress_handler(step, VM_STEPS_PER_CALL)

    @event.listens_for(Engine, "before_cursor_execute")
    def _statement(*_args) -> None:
        if counters.mine():
            counters.statements += 1

    @event.listens_for(Session, "loaded_as_persistent")
    def _row(_session, _instance) -> None:
        if counters.mine():
            counters.rows += 1

    log = log_path.open("a", buffering=1)
    tick, plan = dispatcher_module.Dispatcher.tick, dispatcher_module.Dispatcher._plan

    def timed_tick(self) -> None:
        counters.thread = threading.current_thread()
        counters.reset()
        wall, cpu = time.perf_counter(), time.thread_time()
        tick(self)
        wall, cpu = time.perf_counter() - wall, time.thread_time() - cpu
        counted = (counters.statements, counters.rows, counters.vm_kilosteps)
        counters.thread = None  # the count below is the bench's, not the dispatcher's
        with self.store.session() as s:
            done = s.scalar(select(func.count()).select_from(ShardRow).where(ShardRow.state == "done"))
        log.write(
            json.dumps(
                {
                    "wall_s": wall,
                    "cpu_s": cpu,
                    "statements": counted[0],
                    "rows": counted[1],
                    "vm_kilosteps": counted[2],
                    "shards_done": done,
                    "at": time.time(),
                }
            )
            + "\n"
        )

    def timed_plan(self, job) -> None:
        start = time.perf_counter()
        plan(self, job)
        log.write(json.dumps({"plan_s": time.perf_counter() - start, "job": job.id}) + "\n")

    def timed_commit(*args, **kwargs):
        start = time.perf_counter()
        info = commit(*args, **kwargs)
        log.write(json.dumps({"commit_s": time.perf_counter() - start}) + "\n")
        return info

    commit = dataset_kinds.commit
    dataset_kinds.commit = timed_commit
    dispatcher_module.Dispatcher.tick = timed_tick
    dispatcher_module.Dispatcher._plan = timed_plan
    generate_kind.submit_shard = standin_submit


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--home", type=Path, required=True)
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--log", type=Path, required=True)
    args = parser.parse_args()
    instrument(TickCounters(), args.log)
    settings = Settings(home=args.home, port=args.port)  # limits from MORPHID_* in the environment
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="warning")


if __name__ == "__main__":
    main()
