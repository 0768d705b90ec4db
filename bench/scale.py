"""How morphid's own costs grow with a job's size, physics replaced by a stand-in.

    nice -n 10 .venv/bin/python bench/scale.py coordinator [--robots 1000 10000 160000] [--trials 2]
    nice -n 10 .venv/bin/python bench/scale.py dataset [--shards 160 1600 16000]
    nice -n 10 .venv/bin/python bench/scale.py bytes [--shards /work/data/lc3200/data/shard-0000*.parquet]
    nice -n 10 .venv/bin/python bench/scale.py ingest [--gib 3] [--object-store-gib 1]
    .venv/bin/python bench/scale.py plot   (docs/img/scale.png from the JSON the others wrote)

Every figure comes from production code (coordinator, dispatcher, store, shard writer,
commit, Dataset, trainer data path); only the rollout is the stand-in of bench/standin.py,
which writes shards of the real schema and realistic size without PyBullet. Each section
writes its figures to <workdir>/scale-<section>.json as well as printing them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

DEFAULT_WORKDIR = Path("/work/data/scale")


def _save(workdir: Path, section: str, figures: list) -> None:
    path = workdir / f"scale-{section}.json"
    path.write_text(json.dumps([dataclasses.asdict(f) if dataclasses.is_dataclass(f) else f for f in figures], indent=1))
    print(f"(figures in {path})")


def coordinator(args: argparse.Namespace) -> None:
    from bench.scale_jobs import run_job

    print(f"coordinator: generate jobs of {args.robots} robots, {args.trials} trials each, stand-in rollout "
          "(real schema and size, no physics), local Ray with 2 CPUs")
    figures = []
    for robots in args.robots:
        f = run_job(robots, args.trials, args.workdir, args.max_seconds)
        figures.append(f)
        print(f"\n{robots} robots, {f.shards} shards: {f.finished} in {f.job_s:.1f} s ({f.ticks} ticks)")
        print(f"  POST {f.submit_ms:.1f} ms, planning {f.plan_s * 1000:.1f} ms, final tick (commit) {f.commit_s:.2f} s")
        for name, values, unit in (("tick CPU", f.tick_cpu_ms, "ms"), ("statements/tick", f.statements, ""),
                                   ("ORM rows/tick", f.rows, ""), ("SQLite kilo-steps/tick", f.vm_kilosteps, "")):
            print(f"  {name:24s}" + "  ".join(f"{k} {v:.1f}{unit}" for k, v in values.items()))
        print(f"  coordinator RSS peak {f.rss_mb:.0f} MB, database {f.db_mb:.2f} MB, dataset {f.dataset_mb:.0f} MB")
        print(f"  GET job p50/p99 {f.get_ms[0]:.1f}/{f.get_ms[1]:.1f} ms, list jobs {f.list_ms[0]:.1f}/{f.list_ms[1]:.1f} ms "
              f"{' '.join(f.notes)}")
    _save(args.workdir, "coordinator", figures)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workdir", type=Path, default=DEFAULT_WORKDIR)
    sections = parser.add_subparsers(dest="section", required=True)
    p = sections.add_parser("coordinator")
    p.add_argument("--robots", type=int, nargs="+", default=[1000, 10_000, 160_000])
    p.add_argument("--trials", type=int, default=2, help="per robot (bytes scale with it; the coordinator's costs do not)")
    p.add_argument("--max-seconds", type=float, default=900, help="cancel a job still running after this long")
    p.set_defaults(run=coordinator)
    args = parser.parse_args()
    args.workdir.mkdir(parents=True, exist_ok=True)
    args.run(args)


if __name__ == "__main__":
    main()
