"""How morphid's own costs grow with a job's size, physics replaced by a stand-in.

    nice -n 10 .venv/bin/python bench/scale.py coordinator [--robots 1000 10000 160000] [--trials 2]
    nice -n 10 .venv/bin/python bench/scale.py dataset [--shards 160 1600 16000]
    nice -n 10 .venv/bin/python bench/scale.py bytes [--datasets /work/data/lc3200 /work/data/scale/ten]
    nice -n 10 .venv/bin/python bench/scale.py ingest [--fits-robots 10000] [--large-robots 130000] [--cap-gib 3.5] [--stream]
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
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

DEFAULT_WORKDIR = Path("/work/data/scale")


def _save(workdir: Path, section: str, figures: list, key: str | None = None) -> None:
    """Write the section's figures; with `key`, replacing only earlier entries of the same
    key (so one size can be measured again without losing the others)."""
    path = workdir / f"scale-{section}.json"
    entries = [dataclasses.asdict(f) for f in figures]
    if key is not None and path.exists():
        fresh = {e[key] for e in entries}
        entries = sorted(
            [e for e in json.loads(path.read_text()) if e[key] not in fresh] + entries, key=lambda e: e[key]
        )
    path.write_text(json.dumps(entries, indent=1))
    print(f"(figures in {path})")


def coordinator(args: argparse.Namespace) -> None:
    from bench.scale_jobs import run_job

    print(
        f"coordinator: generate jobs of {args.robots} robots, {args.trials} trials each, stand-in rollout "
        "(real schema and size, no physics), local Ray with 2 CPUs"
    )
    figures = []
    for robots in args.robots:
        f = run_job(robots, args.trials, args.workdir, args.max_seconds)
        figures.append(f)
        print(f"\n{robots} robots, {f.shards} shards: {f.finished} in {f.job_s:.1f} s ({f.ticks} ticks)")
        print(f"  POST {f.submit_ms:.1f} ms, planning {f.plan_s * 1000:.1f} ms, commit {f.commit_s:.2f} s")
        for name, values, unit in (
            ("tick CPU", f.tick_cpu_ms, "ms"),
            ("statements/tick", f.statements, ""),
            ("ORM rows/tick", f.rows, ""),
            ("SQLite kilo-steps/tick", f.vm_kilosteps, ""),
        ):
            print(f"  {name:24s}" + "  ".join(f"{k} {v:.1f}{unit}" for k, v in values.items()))
        print(f"  coordinator RSS peak {f.rss_mb:.0f} MB, database {f.db_mb:.2f} MB, dataset {f.dataset_mb:.0f} MB")
        print(
            f"  GET job p50/p99 {f.get_ms[0]:.1f}/{f.get_ms[1]:.1f} ms, list jobs {f.list_ms[0]:.1f}/{f.list_ms[1]:.1f} ms "
            f"{' '.join(f.notes)}"
        )
    _save(args.workdir, "coordinator", figures, key="robots")


def dataset(args: argparse.Namespace) -> None:
    from bench.scale_dataset import ROBOTS_PER_SHARD, measure

    print(
        f"dataset: stand-in shards of {ROBOTS_PER_SHARD} robot(s) x {args.trials} trials (real schema, no physics); "
        "commit as a job does (writers' hashes) and re-hashing every shard, side by side"
    )
    print(
        f"{'shards':>7} {'MB':>7} {'write s':>8} {'commit s':>9} {'re-hash s':>9} {'info.json kB':>13} {'robots kB':>10} "
        f"{'open s':>7} {'Ray Data s':>11} {'DuckDB s':>9}"
    )
    figures = []
    for shards in args.shards:
        f = measure(shards, args.trials, args.workdir)
        figures.append(f)
        print(
            f"{f.shards:7d} {f.data_mb:7.1f} {f.write_s:8.1f} {f.commit_s:9.2f} {f.commit_reading_s:9.2f} {f.info_kb:13.1f} "
            f"{f.robots_kb:10.1f} {f.open_s:7.3f} {f.ray_data_s:11.2f} {f.duckdb_s:9.2f}",
            flush=True,
        )
    _save(args.workdir, "dataset", figures, key="shards")


def shard_bytes(args: argparse.Namespace) -> None:
    from bench.scale_bytes import measure_shards

    figures = [measure_shards(str(path), sorted(path.glob("data/shard-*.parquet"))) for path in args.datasets]
    for f in figures:
        print(f"\n{f.source}: {f.trials_per_robot:.0f} trials per robot, {f.trials_per_shard:.0f} per shard")
        for name, g in f.formats.items():
            print(
                f"  {name:40s} {g.bytes_per_trial:8.0f} B/trial, {g.mb_per_1000_robots_at_10_trials:6.1f} MB per 1,000 "
                f"robots at 10 trials; encode {g.encode_s_per_1000_trials:5.2f} s per 1,000 trials, "
                f"read {g.read_ms_per_trial:5.3f} ms a trial"
            )
        print("  format 4 per column (B/trial): " + ", ".join(f"{k} {v:.0f}" for k, v in f.per_column.items()))
        for name, (size, seconds) in f.options.items():
            print(f"  format 4, {name:26s} {size:8.0f} B/trial, encode {seconds:5.2f} s per 1,000 trials")
    _save(args.workdir, "bytes", figures)


def ingest(args: argparse.Namespace) -> None:
    import ray

    from bench.scale_ingest import measure, write_dataset

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="warning")
    sizes = {"fits": args.fits_robots, "larger than memory": args.large_robots}
    written = {
        label: (
            args.workdir / f"ingest-{robots}",
            write_dataset(args.workdir / f"ingest-{robots}", robots, args.trials, args.shard_size),
        )
        for label, robots in sizes.items()
    }
    ray.shutdown()
    cap, store = int(args.cap_gib * 2**30), int(args.object_store_gib * 2**30)
    mode = "streamed (windows recomputed every epoch)" if args.stream else "materialised"
    print(
        f"ingest: stand-in datasets ({args.trials} trials per robot, {args.shard_size} robots per shard), the "
        f"trainer's data path (split_datasets + torch_batches, no model), windows {mode}, 2 CPUs, object store "
        f"{args.object_store_gib} GiB, all processes capped at {args.cap_gib} GiB"
    )
    figures = []
    for label, (root, gb) in written.items():
        name = label.replace(" ", "-") + ("-streamed" if args.stream else "")
        f = measure(name, root, gb, cap, store, args.workdir, stream=args.stream)
        figures.append(f)
        print(
            f"  {label:20s} {f.dataset_gb:5.2f} GB, {f.windows} windows: materialise {f.materialise_s:.0f} s, epoch "
            f"{f.epoch_s:.0f} s -> {f.windows_per_s_first_epoch:.0f} windows/s first epoch, {f.windows_per_s_epoch:.0f} "
            f"windows/s later epochs; peak cgroup {f.peak_cgroup_gb} GB, peak RSS {f.peak_rss_gb:.2f} GB, "
            f"spilled {f.spilled_gb:.2f} GB",
            flush=True,
        )
    _save(args.workdir, "ingest", figures, key="label")
    if not args.keep:
        for root, _ in written.values():
            shutil.rmtree(root)


def plot(args: argparse.Namespace) -> None:
    """Cost against robots, log-log: per tick before and after the dispatcher fix, and
    what a job of that size costs in total (commit, meta/, opening, the database)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def load(path: Path) -> list[dict]:
        return json.loads(path.read_text()) if path.exists() else []

    def last(values: dict[str, float]) -> float:
        return [v for v in values.values() if v == v][-1]  # the latest fifth the job reached (a cut job stops early)

    now, before = load(args.workdir / "scale-coordinator.json"), load(args.before / "scale-coordinator.json")
    datasets = load(args.workdir / "scale-dataset.json")
    fig, (ticks, times, sizes) = plt.subplots(1, 3, figsize=(16, 5))
    for runs, style, when in ((before, "--", "before"), (now, "-", "now")):
        robots = [r["robots"] for r in runs]
        ticks.plot(
            robots, [last(r["tick_cpu_ms"]) for r in runs], "o" + style, color="C0", label=f"tick CPU, ms ({when})"
        )
        ticks.plot(
            robots, [last(r["rows"]) for r in runs], "s" + style, color="C1", label=f"shard rows read per tick ({when})"
        )
    ticks.set(
        xscale="log",
        yscale="log",
        xlabel="robots in the job (25 per shard)",
        title="dispatcher, per tick (last fifth reached;\nthe 160k job before was cut at 7%)",
    )
    ticks.legend(fontsize=8)
    robots = [r["robots"] for r in now]
    times.plot(robots, [r["plan_s"] for r in now], "s-", label="planning (coordinator job)")
    times.plot(robots, [r["commit_s"] for r in now], "o-", label="commit (coordinator job, 25-robot shards)")
    sizes.plot(robots, [r["db_mb"] for r in now], "s-", label="job database, MB")
    sizes.plot(robots, [r["rss_mb"] for r in now], "^-", label="coordinator RSS, MB")
    sizes.plot(robots, [r["dataset_mb"] / 1000 for r in now], "o-", label="dataset, GB (2 trials per robot)")
    if datasets:
        robots = [d["robots"] for d in datasets]
        times.plot(robots, [d["commit_s"] for d in datasets], "o:", label="commit now (1-robot shards)")
        times.plot(robots, [d["commit_reading_s"] for d in datasets], "x:", label="commit re-hashing (1-robot shards)")
        times.plot(robots, [d["open_s"] for d in datasets], "v:", label="Dataset.open")
        times.plot(robots, [d["ray_data_s"] for d in datasets], "<:", label="Ray Data build + count")
        times.plot(robots, [d["duckdb_s"] for d in datasets], ">:", label="DuckDB count")
        sizes.plot(robots, [d["info_kb"] / 1000 for d in datasets], "d:", label="meta/info.json, MB")
        sizes.plot(robots, [d["robots_kb"] / 1000 for d in datasets], "p:", label="meta/robots.parquet, MB")
    times.set(xscale="log", yscale="log", xlabel="robots", ylabel="seconds", title="time per job or dataset")
    sizes.set(xscale="log", yscale="log", xlabel="robots", title="size")
    for ax in (times, sizes):
        ax.legend(fontsize=7)
    fig.suptitle("morphid's own costs against job size; physics replaced by a stand-in writing real-schema shards")
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workdir", type=Path, default=DEFAULT_WORKDIR)
    sections = parser.add_subparsers(dest="section", required=True)
    p = sections.add_parser("coordinator")
    p.add_argument("--robots", type=int, nargs="+", default=[1000, 10_000, 160_000])
    p.add_argument(
        "--trials", type=int, default=2, help="per robot (bytes scale with it; the coordinator's costs do not)"
    )
    p.add_argument("--max-seconds", type=float, default=900, help="cancel a job still running after this long")
    p.set_defaults(run=coordinator)
    p = sections.add_parser("dataset")
    p.add_argument("--shards", type=int, nargs="+", default=[160, 1600, 16_000])
    p.add_argument("--trials", type=int, default=2)
    p.set_defaults(run=dataset)
    p = sections.add_parser("bytes")
    p.add_argument(
        "--datasets",
        type=Path,
        nargs="+",
        default=[Path("/work/data/lc3200"), DEFAULT_WORKDIR / "ten"],
        help="dataset folders (data/shard-*.parquet are read, never written)",
    )
    p.set_defaults(run=shard_bytes)
    p = sections.add_parser("ingest")
    p.add_argument("--fits-robots", type=int, default=10_000)
    p.add_argument("--large-robots", type=int, default=130_000, help="~4.5 GB of shards at 2 trials")
    p.add_argument("--trials", type=int, default=2)
    p.add_argument("--cap-gib", type=float, default=3.5, help="memory of the whole process tree (cgroup)")
    p.add_argument("--object-store-gib", type=float, default=1.0)
    p.add_argument("--shard-size", type=int, default=25, help="robots per shard")
    p.add_argument(
        "--stream", action="store_true", help="the stream training option: no materialisation, windows per epoch"
    )
    p.add_argument("--keep", action="store_true", help="keep the datasets for another run")
    p.set_defaults(run=ingest)
    p = sections.add_parser("plot")
    p.add_argument(
        "--before", type=Path, default=DEFAULT_WORKDIR / "base-out", help="a workdir of a run before the fix"
    )
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "img" / "scale.png")
    p.set_defaults(run=plot)
    args = parser.parse_args()
    args.workdir.mkdir(parents=True, exist_ok=True)
    args.run(args)


if __name__ == "__main__":
    main()
