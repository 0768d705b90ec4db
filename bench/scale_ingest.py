"""Trainer ingest: windows per second through the trainer's own data path, from a dataset
that fits in memory and from one larger than the memory the whole process tree may use.

The parent writes stand-in datasets (bench/standin.py, through Ray tasks, committed by
the production commit), then runs the measurement in a child process placed in a cgroup
(v1 memory controller) capped at `cap` bytes, which its Ray (raylet, object store in
/dev/shm, workers) inherits: page cache, shared memory and every RSS count against it.
The child runs what trainer.training.train runs before the model sees a batch:
split_datasets (Ray Data reads the shards, computes the windows' features in Ray tasks,
materialises them in the object store, which spills to disk past `object_store` bytes),
then one epoch of torch_batches with the local shuffle buffer. The model itself is left
out: this is the rate the data path can feed. Streamed (the `stream` training option),
nothing is materialised: the epoch reads the shards and computes the windows as it goes,
and the page cache is dropped first (when permitted), so the shards come from the disk.

    python bench/scale_ingest.py ROOT OBJECT_STORE_BYTES RESULT.json [stream]   (the child)
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.memory import tree_rss_bytes

CGROUP_ROOT = Path("/sys/fs/cgroup/memory")
BATCH_SIZE = 256  # the trainer's default batch
SAMPLE_S = 0.5  # how often the child samples its process tree's RSS
REPO = Path(__file__).resolve().parents[1]


@dataclass
class IngestFigures:
    label: str
    dataset_gb: float
    windows: int
    materialise_s: float
    epoch_s: float
    windows_per_s_first_epoch: float  # materialise + one epoch
    windows_per_s_epoch: float  # an epoch over the materialised windows
    cap_gb: float | None  # the cgroup's limit; None when no cgroup could be made
    peak_cgroup_gb: float | None  # the cgroup's own high-water mark (RSS + shm + page cache)
    peak_rss_gb: float  # sampled RSS of the child and its descendants
    spilled_gb: float


def write_dataset(root: Path, robots: int, trials: int, shard_size: int = 25) -> float:
    """A committed stand-in dataset of `robots`; returns its shard bytes in GB."""
    import ray
    from morphid.schemas.babbling import BabblingSettings
    from morphid.schemas.dataset_format import robots_schema
    from morphid.schemas.dataset_layout import DatasetLayout
    from morphid.schemas.generation import GenerateSpec, plan_shards
    from morphid.workers.shard_writer import commit_dataset, rows_to_table

    from bench.standin import standin_info, standin_task

    if (layout := DatasetLayout.at(root)).is_committed():
        return sum(s.bytes for s in layout.read_info().shards) / 1e9
    shutil.rmtree(root, ignore_errors=True)
    spec = GenerateSpec(robots=robots, seed=4, shard_size=shard_size, babbling=BabblingSettings(trials=trials))
    results = ray.get([standin_task.remote(plan, spec, str(root)) for plan in plan_shards(spec)])
    rows = [row for r in results for row in r.robots]
    info = standin_info(root.name, spec, results)
    shards = [r.shard for r in results]
    commit_dataset(str(root), info, rows_to_table(rows, robots_schema()), shards, hashed_by_writers=True)
    return sum(r.shard.bytes for r in results) / 1e9


def _cgroup(cap: int) -> Path | None:
    group = CGROUP_ROOT / f"morphid-scale-ingest-{os.getpid()}"
    try:
        group.mkdir()
        (group / "memory.limit_in_bytes").write_text(str(cap))
    except OSError:
        return None
    return group


def measure(
    label: str, root: Path, dataset_gb: float, cap: int, object_store: int, workdir: Path, *, stream: bool = False
) -> IngestFigures:
    group = _cgroup(cap)
    out = workdir / f"ingest-{label}.json"
    enter = f"echo $$ > {group / 'cgroup.procs'} && " if group else ""
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    if stream:
        _drop_page_cache()
    try:
        subprocess.run(
            [
                "sh",
                "-c",
                f'{enter}exec "$0" "$@"',
                sys.executable,
                __file__,
                str(root),
                str(object_store),
                str(out),
                *(["stream"] if stream else []),
            ],
            env=env,
            check=True,
        )
        peak = int((group / "memory.max_usage_in_bytes").read_text()) / 1e9 if group else None
    finally:
        if group:
            _remove(group)
    child = json.loads(out.read_text())
    return IngestFigures(
        label=label,
        dataset_gb=dataset_gb,
        cap_gb=cap / 1e9 if group else None,
        peak_cgroup_gb=peak,
        windows_per_s_first_epoch=child["windows"] / (child["materialise_s"] + child["epoch_s"]),
        windows_per_s_epoch=child["windows"] / child["epoch_s"],
        **child,
    )


def _drop_page_cache() -> None:
    """Written shards sit in the page cache; a streamed epoch should read them from disk."""
    os.sync()
    try:
        Path("/proc/sys/vm/drop_caches").write_text("1")
    except OSError:
        print("  (the page cache could not be dropped: shards may come from memory)", flush=True)


def _remove(group: Path) -> None:
    """The cgroup, once every process of it has ended (Ray's may take a moment)."""
    for _ in range(60):
        try:
            group.rmdir()
            return
        except OSError:
            time.sleep(1)


def _spilled_bytes() -> int:
    import ray
    from ray._private.internal_api import memory_summary

    for line in memory_summary(address=ray.get_runtime_context().gcs_address, stats_only=True).splitlines():
        if line.startswith("Spilled"):
            return int(float(line.split()[1]) * 2**20)  # "Spilled N MiB, M objects, ..."
    return 0


def child(root: Path, object_store: int, out: Path, stream: bool) -> None:
    import ray
    import ray.data
    from morphid.trainer.data import split_datasets, torch_batches
    from morphid.trainer.dataset import Dataset
    from morphid.trainer.splits import split_robots
    from morphid.trainer.training import ordered_data

    peak = [0]
    done = threading.Event()

    def sample() -> None:
        while not done.wait(SAMPLE_S):
            peak[0] = max(peak[0], tree_rss_bytes(os.getpid()))

    threading.Thread(target=sample, daemon=True).start()
    ray.init(
        num_cpus=2,
        object_store_memory=object_store,
        include_dashboard=False,
        log_to_driver=False,
        logging_level="warning",
    )
    ray.data.DataContext.get_current().enable_progress_bars = False
    dataset = Dataset.open(root)
    split = split_robots(dataset.robots().column("code").to_pylist(), 0, 0.15, 0.15)
    start = time.perf_counter()
    with ordered_data():
        train = split_datasets(dataset, split, names=("train",), stream=stream)["train"]
    materialise_s = time.perf_counter() - start
    start, windows = time.perf_counter(), 0
    for features, _labels in torch_batches(train.iterator(), BATCH_SIZE, shuffle_seed=0):
        windows += len(features)
    epoch_s = time.perf_counter() - start
    spilled = _spilled_bytes()
    done.set()
    out.write_text(
        json.dumps(
            {
                "windows": windows,
                "materialise_s": materialise_s,
                "epoch_s": epoch_s,
                "peak_rss_gb": peak[0] / 1e9,
                "spilled_gb": spilled / 1e9,
            }
        )
    )
    ray.shutdown()


if __name__ == "__main__":
    child(Path(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3]), sys.argv[4:] == ["stream"])
