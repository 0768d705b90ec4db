"""`morphid train` and `morphid evaluate`: a model from a dataset, and its report.

Both are thin: the work is trainer.training.run_training and trainer.evaluation; this
module makes train's flags from the training options (schemas.training), shows a progress
bar, adds the render gallery (which needs the workers' renderer, so it cannot live in the
trainer) and turns user mistakes into one-line errors.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

from morphid.schemas.training import TrainingOptions
from morphid.services.cli.errors import UsageError, validation_message
from morphid.services.cli.option_flags import add_option_flags, set_options

if TYPE_CHECKING:
    from morphid.services.settings import Settings
    from morphid.trainer.config import TrainConfig
    from morphid.trainer.dataset import Dataset

HOME_ENV = "MORPHID_HOME"
# The flags' names before they were made from the options, kept so existing commands still work.
FLAG_ALIASES = {
    "architecture": ("--model",),
    "learning_rate": ("--lr",),
    "noise_std": ("--noise",),
    "split_seed": ("--seed",),
    "use_gpu": ("--gpu",),
}


def _settings() -> Settings:
    from morphid.services.settings import Settings

    return Settings()


def _quiet_ray() -> None:
    """Our progress bar replaces Ray Data's per-dataset progress logging and its advice
    on parallelism, which is moot for a few shards."""
    import ray.data

    logging.getLogger("ray.data").setLevel(logging.ERROR)
    warnings.filterwarnings("ignore", message="The maximum number of concurrent tasks", category=UserWarning)
    ray.data.DataContext.get_current().enable_progress_bars = False


def _open_dataset(location: str) -> Dataset:
    from morphid.schemas.dataset_layout import NotADatasetError
    from morphid.trainer.dataset import Dataset

    try:
        return Dataset.open(location)
    except (NotADatasetError, ValueError) as e:
        raise UsageError(str(e)) from None


def _train_config(args: argparse.Namespace) -> TrainConfig:
    from morphid.trainer.config import TrainConfig
    from pydantic import ValidationError

    location = args.dataset if "://" in args.dataset else str(Path(args.dataset).resolve())
    try:
        options = TrainingOptions(**set_options(args, TrainingOptions))
    except ValidationError as e:
        raise UsageError(validation_message(e)) from None
    return TrainConfig.of(options, location, str(args.registry or _settings().models_dir))


def cmd_train(args: argparse.Namespace) -> int:
    import ray
    from morphid.services.console import progress_bar
    from morphid.services.gallery import gallery_hook
    from morphid.trainer.metrics import Metrics
    from morphid.trainer.report import stop_summary, summary_line
    from morphid.trainer.training import connect_ray, run_training
    from ray.train import TrainingFailedError

    config = _train_config(args)
    dataset = _open_dataset(config.dataset)
    local = args.ray_address is None and not os.environ.get("RAY_ADDRESS")
    connect_ray(args.ray_address)
    cpus = int(ray.cluster_resources().get("CPU", 0))
    if local and config.workers > cpus:  # a cluster may scale up; a local Ray would wait forever
        raise UsageError(f"--workers {config.workers} needs {config.workers} CPUs; the local Ray has {cpus}")
    _quiet_ray()
    with progress_bar(config.epochs, "epochs", config.model_name) as bar:

        def progress(epoch: int, epochs: int, metrics: Mapping[str, float]) -> None:
            bar.n = epoch
            if metrics.get("stopped_early") and epoch < epochs:  # the last epoch: say why the bar ends short
                bar.set_description(f"{config.model_name}: stopped early (patience {config.patience})")
            bar.set_postfix(
                loss=f"{metrics['train_loss']:.3f}",
                val_loss=f"{metrics['val_loss']:.3f}",
                val_tot=f"{metrics['val_tot_acc']:.3f}",
                best=metrics.get("best_epoch", "-"),
                rate=f"{metrics['train_samples_per_s']:.0f}/s",
            )

        try:
            registered = run_training(config, progress, extend_report=gallery_hook(dataset, args.gallery))
        except ValueError as e:
            raise UsageError(str(e)) from None
        except TrainingFailedError as e:
            print(
                f"morphid: training failed ({type(e).__name__}); run the same command again to resume "
                f"from the last checkpoint",
                file=sys.stderr,
            )
            return 1
    card = registered.card
    train, test = (Metrics.from_dict(card.metrics[key]) for key in ("train_robots", "test_robots"))
    print(f"{registered.name} v{registered.version}: {card.architecture.label}; {stop_summary(card)}")
    print(f"  training robots ({train.count}, per robot): {summary_line(train)}")
    print(f"  held-out robots ({test.count}, per robot): {summary_line(test)}")
    print(f"  {registered.path}")
    return 0


def _sensors(text: str | None):
    """--sensors as a SensorModel (None: the physics' truth); a bad model is one line naming the field."""
    from morphid.schemas.world import SensorModel
    from pydantic import ValidationError

    if text is None:
        return None
    try:
        return SensorModel.model_validate_json(text)
    except ValidationError as e:
        raise UsageError(f"--sensors: {validation_message(e)}") from None


def cmd_evaluate(args: argparse.Namespace) -> int:
    from morphid.services.gallery import gallery_hook
    from morphid.trainer.evaluation import evaluate_model
    from morphid.trainer.registry import ModelNotFoundError, ModelRegistry
    from morphid.trainer.report import summary_line, write_report

    registry = ModelRegistry(args.registry or _settings().models_dir)
    try:
        registered = registry.resolve(args.model)
    except (ModelNotFoundError, ValueError) as e:
        raise UsageError(str(e)) from None
    dataset = _open_dataset(args.dataset)
    out = (
        args.out or _settings().home / "reports" / f"{registered.name}-v{registered.version}-{dataset.info.dataset_id}"
    )
    try:
        evaluation = evaluate_model(registered, dataset, _sensors(args.sensors))
    except ValueError as e:
        raise UsageError(str(e)) from None
    extra = gallery_hook(dataset, args.gallery)(evaluation, out)
    report = write_report(out, evaluation, registered.card, registered.history(), extra)
    print(
        f"{registered.name} v{registered.version} on {evaluation.dataset_id}, {evaluation.robots.count} held-out robots"
    )
    print(f"  per window: {summary_line(evaluation.windows)}")
    print(f"  per robot ({evaluation.windows_per_robot:.3g} windows combined): {summary_line(evaluation.robots)}")
    print(report)
    return 0


def register(commands: argparse._SubParsersAction) -> None:
    p = commands.add_parser("train", help="train a classifier on Ray Train and register it")
    p.add_argument("--dataset", required=True, help="dataset folder or URI")
    add_option_flags(p, TrainingOptions, FLAG_ALIASES)
    p.add_argument("--gallery", type=int, help="robots in the render gallery (default: nine, as in the paper; 0: none)")
    p.add_argument("--registry", type=Path, help=f"model registry (default ${HOME_ENV}/models)")
    p.add_argument(
        "--ray-address", default=None, help="join this Ray cluster (default: $RAY_ADDRESS, else a local Ray)"
    )
    p.set_defaults(func=cmd_train)
    p = commands.add_parser("evaluate", help="evaluate a registered model on held-out robots; write its report")
    p.add_argument("--model", required=True, help="NAME or NAME:VERSION")
    p.add_argument("--dataset", required=True, help="dataset folder or URI")
    p.add_argument("--out", type=Path, help=f"report folder (default ${HOME_ENV}/reports/NAME-vVERSION-DATASET)")
    p.add_argument(
        "--sensors",
        metavar="JSON",
        help="score the recordings as these sensors (a SensorModel) would have made them (default: the physics' truth)",
    )
    p.add_argument("--gallery", type=int, help="robots in the render gallery (default: nine, as in the paper; 0: none)")
    p.add_argument("--registry", type=Path, help=f"model registry (default ${HOME_ENV}/models)")
    p.set_defaults(func=cmd_evaluate)
