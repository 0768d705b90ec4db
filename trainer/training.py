"""The Ray Train run: split, normalise, train with checkpoints, evaluate, register.

`run_training(config)` is the one entry point, for the CLI and the coordinator alike. The
per-worker loop is a plain function of a config dict (Ray's own pattern): everything
cluster-specific is in ScalingConfig / RunConfig. Checkpoints go under
<registry>/.runs/<run id>, where the run id is a hash of what the config computes, so
running an interrupted config again picks up its last checkpoint (Ray Train's
restoration of a run by name and storage path) and a finished run's folder is removed
once its model is registered.

With one worker a run is a function of (dataset, config): Ray Data keeps block order
(`ordered_data`, and the ingest options of `fit`), every epoch draws its shuffle and its
torch RNG (dropout, noise) from (split seed, epoch, rank), and torch runs deterministic
kernels, so the same inputs give bit-identical weights and metrics, resumed or not.
docs/architecture.md says where that ends (several workers, GPUs).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import ray
import torch
from morphid.schemas.constants import SUBSTEPS_PER_STEP
from morphid.schemas.model_inputs import FEATURE_NAMES, NUM_INPUTS
from morphid.schemas.morphology import HEAD_NAMES, LEG_PAIRS, UNORDERED_LEG_PAIRS
from morphid.schemas.ray_connection import connect_ray
from morphid.schemas.seeding import Purpose, rng_for
from morphid.schemas.version import __version__
from morphid.trainer.checkpoint import TrainState
from morphid.trainer.config import TrainConfig
from morphid.trainer.data import (
    feature_normalisation,
    split_datasets,
    torch_batches,
    window_length,
)
from morphid.trainer.dataset import Dataset
from morphid.trainer.evaluation import Evaluation, evaluate
from morphid.trainer.models import ARCHITECTURES, HEAD_SIZES, Classifier, build_model
from morphid.trainer.predict import Predictor, save_weights
from morphid.trainer.registry import (
    HISTORY_FILE,
    SPLITS_FILE,
    ArchitectureCard,
    DatasetRef,
    FeatureCard,
    LabelCard,
    ModelCard,
    ModelRegistry,
    NormalisationCard,
    RegisteredModel,
    SplitCard,
    TrainingCard,
)
from morphid.trainer.report import write_report
from morphid.trainer.splits import SPLIT_NAMES, RobotSplit, held_out, split_robots
from morphid.trainer.steps import EpochTotals, train_epoch, validate_epoch

RUNS_DIR = ".runs"  # under the registry root; not a valid model name, so never listed as one
CHECKPOINTS_KEPT = 2
ProgressCallback = Callable[[int, int, Mapping[str, float]], None]  # (epoch, epochs, metrics)
ReportHook = Callable[[Evaluation, Path], Mapping[str, str]]  # -> extra figures {title: file}


@contextlib.contextmanager
def ordered_data() -> Iterator[None]:
    """Ray Data datasets created inside keep their blocks in input (shard) order.

    By default Ray Data hands blocks on as their tasks finish, so the windows of a
    materialised split, the order in which their moments are combined into the
    normalisation and the batches of every epoch would change from run to run. A dataset
    snapshots the DataContext when it is created, so the setting is needed only while the
    run's datasets are built; it is restored afterwards.
    """
    from ray.data import DataContext

    options = DataContext.get_current().execution_options
    before, options.preserve_order = options.preserve_order, True
    try:
        yield
    finally:
        options.preserve_order = before


def _deterministic_torch(device: torch.device) -> None:
    """Deterministic kernels where torch has them; where it has none (some CUDA
    backward passes) it warns instead of failing, and reproducibility ends there."""
    if device.type == "cuda":
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")  # read when cuBLAS starts
        torch.backends.cudnn.benchmark = False
    torch.use_deterministic_algorithms(True, warn_only=True)


def epoch_seeds(split_seed: int, epoch: int, rank: int) -> tuple[int, int]:
    """(local shuffle seed, torch seed) of one epoch on one worker. Drawing them per epoch,
    rather than once per process, is what makes a resumed run draw the dropout masks and
    noise an uninterrupted one would."""
    rng = rng_for(split_seed, Purpose.TRAINING, epoch, rank)
    return int(rng.integers(2**31)), int(rng.integers(2**63))


def train_loop_per_worker(loop: dict[str, Any]) -> None:
    """One Ray Train worker: resume from the last checkpoint if there is one, then train
    epoch by epoch, reporting metrics and a checkpoint after each."""
    import ray.train
    import ray.train.torch

    config: TrainConfig = loop["config"]
    norm: NormalisationCard = loop["normalisation"]
    context = ray.train.get_context()
    rank, world = context.get_world_rank(), context.get_world_size()
    device = ray.train.torch.get_device()
    _deterministic_torch(device)
    torch.manual_seed(config.split_seed)  # the initial weights (DDP then broadcasts rank 0's)
    model = build_model(
        config.architecture,
        config.width,
        loop["window"],
        np.array(norm.mean),
        np.array(norm.std),
        config.dropout,
        config.noise_std,
        config.mirror,
    )
    state = TrainState()
    checkpoint = ray.train.get_checkpoint()
    if checkpoint is not None:
        with checkpoint.as_directory() as folder:
            state = TrainState.load(folder)
        model.load_state_dict(state.model)
        state.resumed_at.append(state.epoch)
    model = ray.train.torch.prepare_model(model)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    if state.optimizer:
        optimizer.load_state_dict(state.optimizer)
    train_shard, val_shard = ray.train.get_dataset_shard("train"), ray.train.get_dataset_shard("val")
    clip = ARCHITECTURES[config.architecture].gradient_clip
    while not state.finished(config.epochs):
        epoch, start = state.epoch + 1, time.perf_counter()
        shuffle_seed, torch_seed = epoch_seeds(config.split_seed, epoch, rank)
        torch.manual_seed(torch_seed)
        train = train_epoch(
            model,
            torch_batches(train_shard, config.batch_size, shuffle_seed),
            optimizer,
            leg_weight=config.leg_loss_weight,
            gradient_clip=clip,
            device=device,
            bf16=config.bf16,
            rename_legs=config.rename_legs,
        )
        val = validate_epoch(
            model,
            torch_batches(val_shard, config.batch_size),
            leg_weight=config.leg_loss_weight,
            device=device,
            bf16=config.bf16,
        )
        metrics = {
            "epoch": epoch,
            **_all_reduce(train, world, device).summary("train"),
            **_all_reduce(val, world, device).summary("val"),
            "epoch_s": time.perf_counter() - start,
        }
        state.record(metrics, _unwrap(model).state_dict(), optimizer.state_dict(), config.patience, config.monitor)
        _report(state, metrics, rank)
        if rank == 0 and loop.get("progress") is not None:
            loop["progress"].put(
                (
                    epoch,
                    config.epochs,
                    {**metrics, "best_epoch": state.best_epoch, "stopped_early": state.stopped_early},
                )
            )


def _all_reduce(totals: EpochTotals, world: int, device: torch.device) -> EpochTotals:
    """Sums over all workers, so every worker sees the same metrics and takes the same
    early-stopping decision."""
    if world == 1:
        return totals
    values = totals.as_tensor().to(device)
    torch.distributed.all_reduce(values)
    return EpochTotals.from_tensor(values.cpu(), totals.seconds)


def _unwrap(model: torch.nn.Module) -> Classifier:
    return getattr(model, "module", model)  # DDP wraps the model when there are several workers


def _report(state: TrainState, metrics: dict[str, float], rank: int) -> None:
    """Every worker reports; only rank 0 attaches the checkpoint (it is the same state)."""
    import ray.train

    with tempfile.TemporaryDirectory() as folder:
        checkpoint = None
        if rank == 0:
            state.save(folder)
            checkpoint = ray.train.Checkpoint.from_directory(folder)
        ray.train.report({**metrics, "best_epoch": state.best_epoch}, checkpoint=checkpoint)


def run_training(
    config: TrainConfig,
    on_progress: ProgressCallback | None = None,
    *,
    extend_report: ReportHook | None = None,
) -> RegisteredModel:
    """Train `config` on Ray (starting a local Ray if none is connected), evaluate on the
    held-out robots (and, for comparison, on its training robots) and register the model;
    blocks until done.

    on_progress(epoch, epochs, metrics) runs once per finished epoch, on a helper thread
    of this process; besides the epoch's metrics it gets best_epoch and stopped_early
    (True on the last epoch when early stopping ends the run before `epochs`).
    extend_report(evaluation, folder) may add files to the model's
    folder before it is published (the CLI adds the render gallery) and returns them as
    {title: file name} for the report to link. Raises ray.train.TrainingFailedError when
    the workers fail more than config.max_failures times; running the same config again
    then resumes from the last checkpoint.
    """
    connect_ray()
    dataset = Dataset.open(config.dataset, verify=True)
    window = window_length(dataset)
    build_model(config.architecture, config.width, window, np.zeros(NUM_INPUTS), np.ones(NUM_INPUTS))  # fail fast
    codes = dataset.robots().column("code").to_pylist()
    split = split_robots(codes, config.split_seed, config.test_fraction, config.val_fraction)
    with ordered_data():
        windows = split_datasets(dataset, split, stream=config.stream, sensors=config.sensors)
        normalisation = feature_normalisation(windows["train"])
    if not config.resume:
        shutil.rmtree(run_folder(config), ignore_errors=True)
    state = fit(config, windows, normalisation, window, on_progress)
    model = build_model(
        config.architecture,
        config.width,
        window,
        np.array(normalisation.mean),
        np.array(normalisation.std),
        config.dropout,
    )
    model.load_state_dict(state.best_model if config.restore_best and state.best_model else state.model)
    predictor = Predictor(model, window)
    evaluation = evaluate(predictor, dataset, held_out(codes, split), config.sensors)
    training_robots = evaluate(
        predictor, dataset, split.train, config.sensors
    )  # the same metrics on the robots it trained on

    def write(folder: Path, version: int) -> ModelCard:
        card = _card(config, version, dataset, split, normalisation, window, state, evaluation, training_robots)
        save_weights(model, folder)
        (folder / SPLITS_FILE).write_text(_json(split.to_dict()))
        (folder / HISTORY_FILE).write_text(_json(state.history))
        extra = extend_report(evaluation, folder) if extend_report is not None else None
        write_report(folder, evaluation, card, state.history, extra)
        return card

    registered = ModelRegistry(config.registry).publish(config.model_name, write)
    shutil.rmtree(run_folder(config), ignore_errors=True)
    return registered


def run_folder(config: TrainConfig) -> Path:
    """Where Ray Train keeps the run's checkpoints until its model is registered."""
    return Path(config.registry).resolve() / RUNS_DIR / config.run_id


def fit(
    config: TrainConfig,
    windows: dict[str, ray.data.Dataset],
    normalisation: NormalisationCard,
    window: int,
    on_progress: ProgressCallback | None = None,
) -> TrainState:
    """The TorchTrainer on ready windows {"train", "val"} (columns features, labels), as
    run_training calls it; public for benchmarks. Returns the state of the last checkpoint."""
    from ray.train import CheckpointConfig, DataConfig, FailureConfig, RunConfig, ScalingConfig
    from ray.train.torch import TorchTrainer
    from ray.util.queue import Queue

    progress = Queue(actor_options={"num_cpus": 0}) if on_progress is not None else None
    use_gpu = config.use_gpu if config.use_gpu is not None else ray.cluster_resources().get("GPU", 0) > 0
    trainer = TorchTrainer(
        train_loop_per_worker,
        train_loop_config={
            "config": config,
            "normalisation": normalisation,
            "window": window,
            "progress": progress,
        },
        scaling_config=ScalingConfig(num_workers=config.workers, use_gpu=use_gpu),
        run_config=RunConfig(
            name=config.run_id,
            storage_path=str(run_folder(config).parent),
            checkpoint_config=CheckpointConfig(num_to_keep=CHECKPOINTS_KEPT),
            failure_config=FailureConfig(max_failures=config.max_failures),
        ),
        datasets=windows,
        # every epoch reads the blocks in the same order, so the local shuffle's seed fixes its batches
        dataset_config=DataConfig(datasets_to_split="all", execution_options=_ordered_ingest()),
    )
    with _relay(progress, on_progress):
        result = trainer.fit()
    if result.checkpoint is None:
        raise RuntimeError(f"training run {config.run_id} finished without a checkpoint")
    with result.checkpoint.as_directory() as folder:
        return TrainState.load(folder)


def _ordered_ingest() -> Any:
    """Ray Train's default ingest options, in block order."""
    from ray.train import DataConfig

    options = DataConfig.default_ingest_options()
    options.preserve_order = True
    return options


@contextlib.contextmanager
def _relay(progress: Any, on_progress: ProgressCallback | None) -> Iterator[None]:
    """Hand the workers' per-epoch messages to on_progress while fit() blocks, and the
    last ones after it returns."""
    if progress is None or on_progress is None:
        yield
        return
    from ray.util.queue import Empty

    stop = threading.Event()

    def pump() -> None:
        while not stop.is_set():
            try:
                on_progress(*progress.get(timeout=0.5))
            except Empty:
                continue

    thread = threading.Thread(target=pump, name="morphid-train-progress", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        for item in progress.get_nowait_batch(progress.qsize()):
            on_progress(*item)
        progress.shutdown()


def _card(
    config: TrainConfig,
    version: int,
    dataset: Dataset,
    split: RobotSplit,
    normalisation: NormalisationCard,
    window: int,
    state: TrainState,
    evaluation: Evaluation,
    training_robots: Evaluation,
) -> ModelCard:
    arch = ARCHITECTURES[config.architecture]
    best = next((h for h in state.history if h["epoch"] == state.best_epoch), state.history[-1])
    # the validation metrics, not the throughput: a card is the same for the same inputs
    val = {k: v for k, v in best.items() if k.startswith("val_") and not k.endswith("_samples_per_s")}
    return ModelCard(
        name=config.model_name,
        version=version,
        created_at=datetime.now(UTC),
        package_version=__version__,
        architecture=ArchitectureCard(
            name=config.architecture,
            label=arch.label,
            width=config.width,
            window=window,
            dropout=config.dropout,
            columns=list(arch.columns),
        ),
        features=FeatureCard(
            names=list(FEATURE_NAMES),
            window=window,
            steps=window // SUBSTEPS_PER_STEP,
            substeps_per_step=SUBSTEPS_PER_STEP,
        ),
        normalisation=normalisation,
        labels=LabelCard(
            heads=list(HEAD_NAMES),
            head_sizes=list(HEAD_SIZES),
            leg_pairs=list(LEG_PAIRS),
            unordered_leg_pairs=list(UNORDERED_LEG_PAIRS),
        ),
        dataset=DatasetRef(
            id=dataset.info.dataset_id,
            sha256=dataset.layout.info_sha256(),
            root=config.dataset,
            robots=dataset.info.counts.robots,
            trials=dataset.info.counts.trials,
        ),
        split=SplitCard(
            seed=split.seed,
            test_fraction=config.test_fraction,
            val_fraction=config.val_fraction,
            robots={name: len(split.of(name)) for name in SPLIT_NAMES},
        ),
        training=TrainingCard(
            config=config.model_dump(mode="json"),
            epochs_run=state.epoch,
            best_epoch=state.best_epoch,
            best_val_loss=state.best_val_loss,
            stopped_early=state.stopped_early,
            stopped=state.stop_reason(config.epochs),
            resumed_at=state.resumed_at,
            seconds=sum(h["epoch_s"] for h in state.history),
        ),
        metrics={
            "val": val,
            "test_windows": evaluation.windows.to_dict(),
            "test_robots": evaluation.robots.to_dict(),
            "train_windows": training_robots.windows.to_dict(),
            "train_robots": training_robots.robots.to_dict(),
        },
    )


def _json(value: Any) -> str:
    return json.dumps(value, indent=2)
