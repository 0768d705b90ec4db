"""Training end to end on a real local Ray with a tiny real dataset: 8 robots, 4 trials of
2 gait steps (windows of 32 x 30)."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from morphid.schemas.generation import GenerateSpec
from morphid.services.cli import main
from morphid.services.gallery import GALLERY_FILE, gallery_hook, render_gallery
from morphid.services.train_task import train_result
from morphid.trainer.checkpoint import TrainState
from morphid.trainer.config import TrainConfig
from morphid.trainer.data import feature_normalisation, split_datasets
from morphid.trainer.dataset import Dataset
from morphid.trainer.evaluation import evaluate, evaluate_model
from morphid.trainer.metrics import Metrics
from morphid.trainer.predict import Predictor
from morphid.trainer.registry import ModelRegistry
from morphid.trainer.training import RUNS_DIR, run_folder, run_training
from morphid.workers.generate import run_generation
from ray.train import TrainingFailedError

from tests.faults import crashing_ray

SPEC = GenerateSpec(robots=8, seed=1, shard_size=4, babbling={"trials": 4, "steps": 2})
# Ray Train's controller collects reports every 2 s by default, which would dominate
# epochs of a fraction of a second; the setting is passed on to the controller at fit().
FAST_POLL = {"RAY_TRAIN_HEALTH_CHECK_INTERVAL_S": "0.1"}


@pytest.fixture(scope="module")
def tiny(ray_local, tmp_path_factory):
    root = tmp_path_factory.mktemp("train") / "tiny"
    run_generation(SPEC, str(root), "tiny")
    with pytest.MonkeyPatch.context() as patch:
        for key, value in FAST_POLL.items():
            patch.setenv(key, value)
        yield Dataset.open(root)


def _config(dataset, registry, **overrides):
    fields = dict(
        dataset=dataset.root, registry=str(registry), batch_size=8, learning_rate=3e-3, width=32, patience=None
    )
    return TrainConfig(**{**fields, **overrides})


@pytest.fixture(scope="module")
def fitted(tiny, tmp_path_factory):
    """OM trained for a few epochs on the tiny dataset, registered, with its progress log."""
    registry = tmp_path_factory.mktemp("registry")
    seen = []
    config = _config(tiny, registry, epochs=30, restore_best=False)
    registered = run_training(config, lambda epoch, epochs, metrics: seen.append((epoch, epochs, metrics)))
    return registered, seen


def test_om_fits_its_training_robots(tiny, fitted):
    registered, seen = fitted
    fit = evaluate(Predictor.load(registered.path), tiny, registered.split().train).windows
    assert fit.count == 4 * len(registered.split().train)
    assert fit.tot_acc >= 0.9, fit  # in evaluation mode, from the registry: learning works end to end
    assert [epoch for epoch, _, _ in seen] == list(range(1, 31)) and seen[0][1] == 30
    assert seen[-1][2]["train_loss"] < seen[0][2]["train_loss"]


def test_registered_model_is_complete_and_reproduces_its_report(tiny, fitted):
    registered, _ = fitted
    files = {p.name for p in registered.path.iterdir()}
    assert {
        "model.json",
        "weights.pt",
        "splits.json",
        "history.json",
        "report.json",
        "report.md",
        "accuracy.png",
        "leg_confusion.png",
        "learning_curves.png",
    } <= files
    card = registered.card
    assert card.dataset.id == "tiny" and len(card.dataset.sha256) == 64 and card.architecture.window == 32
    assert card.split.robots == {"train": 5, "val": 1, "test": 2}
    assert [h["epoch"] for h in registered.history()] == list(range(1, 31))
    assert card.training.stopped == "epochs" and card.training.epochs_run == 30
    # the training robots are scored like the held-out ones, and the model fits them
    train = Metrics.from_dict(card.metrics["train_robots"])
    assert train.count == 5 and Metrics.from_dict(card.metrics["train_windows"]).count == 5 * 4
    assert train.tot_acc >= 0.9 and train.tot_acc >= Metrics.from_dict(card.metrics["test_robots"]).tot_acc
    assert train_result(registered)["train_metrics"] == card.metrics["train_robots"]
    # the normalisation is the training split's, not the whole dataset's
    arrays = tiny.arrays()
    train = arrays["features"][np.isin(arrays["code"], sorted(registered.split().train))]
    train = train.reshape(-1, train.shape[-1])
    np.testing.assert_allclose(card.normalisation.mean, train.mean(axis=0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(card.normalisation.std, train.std(axis=0), rtol=1e-4, atol=1e-6)
    # loaded back, the model scores the held-out robots exactly as the run recorded
    again = evaluate_model(registered, tiny)
    assert again.windows == Metrics.from_dict(card.metrics["test_windows"])
    assert again.robots == Metrics.from_dict(card.metrics["test_robots"])
    assert set(again.robot_codes) == registered.split().test
    report = json.loads((registered.path / "report.json").read_text())
    assert report["evaluation"]["windows"]["count"] == 8 and report["paper"]["model"] == "OM"
    assert report["training"]["stopped"] == "epochs" and report["training"]["train_robots"]["count"] == 5
    markdown = (registered.path / "report.md").read_text()
    assert "| **Acc Mean** | ours (OM) |" in markdown and "ran all 30 epochs" in markdown
    assert "## Training robots beside held-out robots" in markdown
    assert not any((registered.path.parent.parent / RUNS_DIR).iterdir())  # checkpoints removed once registered


def test_normalisation_from_ray_data_matches_numpy(tiny, fitted):
    registered, _ = fitted
    windows = split_datasets(tiny, registered.split(), ("train",))["train"]
    stats = feature_normalisation(windows)
    assert np.allclose(stats.mean, registered.card.normalisation.mean) and stats.count == 5 * 4 * 32


def test_two_workers_resume_after_a_crash(tiny, tmp_path):
    """Rank 0's process dies after epoch 2's report, before epoch 3's; the same config run
    again continues from the last checkpoint Ray Train had collected instead of starting over."""
    config = _config(tiny, tmp_path / "registry", epochs=3, workers=2, max_failures=0)

    def rank_0_reports_epoch_3(state, metrics, rank) -> bool:
        return rank == 0 and metrics["epoch"] == 3

    seen = []
    with crashing_ray("morphid.trainer.training", "_report", rank_0_reports_epoch_3, tmp_path / "crashed"):
        with pytest.raises(TrainingFailedError):
            run_training(config)
        assert (tmp_path / "crashed").exists(), "the fault was not injected"
        assert run_folder(config).is_dir()
        registered = run_training(config, lambda epoch, epochs, metrics: seen.append(epoch))
    (resumed,) = registered.card.training.resumed_at
    assert resumed in (1, 2)  # report k blocks until report k - 1 is collected, so epoch 1 at least
    assert seen == list(range(resumed + 1, 4))
    assert [h["epoch"] for h in registered.history()] == [1, 2, 3]
    assert registered.card.training.config["workers"] == 2


def test_train_state_early_stopping_and_round_trip(tmp_path):
    state = TrainState()
    for epoch, val_loss in enumerate([3.0, 2.0, 2.5, 2.6], start=1):
        state.record({"epoch": epoch, "val_loss": val_loss}, {"w": torch.full((2,), float(epoch))}, {}, patience=2)
    assert state.stopped_early and state.best_epoch == 2 and state.finished(epochs=100)
    assert state.stop_reason(epochs=100) == "early_stopping" and state.stop_reason(epochs=4) == "epochs"
    assert torch.equal(state.best_model["w"], torch.full((2,), 2.0)) and torch.equal(
        state.model["w"], torch.full((2,), 4.0)
    )
    state.save(tmp_path)
    loaded = TrainState.load(tmp_path)
    assert loaded.history == state.history and torch.equal(loaded.best_model["w"], state.best_model["w"])


def test_evaluate_cli_writes_the_report(tiny, fitted, tmp_path, capsys):
    registered, _ = fitted
    registry = registered.path.parent.parent
    out = tmp_path / "report"
    assert (
        main(
            [
                "evaluate",
                "--model",
                f"{registered.name}:{registered.version}",
                "--dataset",
                tiny.root,
                "--registry",
                str(registry),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert {"report.md", "report.json", "accuracy.png", "leg_confusion.png", "learning_curves.png"} <= {
        p.name for p in out.iterdir()
    }
    assert "held-out robots" in capsys.readouterr().out
    assert main(["evaluate", "--model", "nothing", "--dataset", tiny.root, "--registry", str(registry)]) == 2
    assert main(["train", "--dataset", str(tmp_path / "none"), "--registry", str(registry)]) == 2
    assert main(["train", "--dataset", tiny.root, "--registry", str(registry), "--workers", "64"]) == 2
    assert ModelRegistry(registry).versions(registered.name) == [registered.version]


def test_train_cli_says_why_training_stopped(tiny, tmp_path, capsys):
    """With patience 1 the run stops long before 40 epochs; the CLI says so on the bar and
    at the end, beside the training and held-out robots' accuracies, and so does the job's
    result."""
    registry = tmp_path / "registry"
    assert (
        main(
            [
                "train",
                "--dataset",
                tiny.root,
                "--registry",
                str(registry),
                "--epochs",
                "40",
                "--patience",
                "1",
                "--width",
                "16",
                "--batch-size",
                "8",
                "--lr",
                "3e-3",
                "--gallery",
                "0",
            ]
        )
        == 0
    )
    out, err = capsys.readouterr()
    registered = ModelRegistry(registry).get("om")
    training = registered.card.training
    assert training.stopped == "early_stopping" and training.epochs_run == training.best_epoch + 1 < 40
    assert f"stopped early after epoch {training.epochs_run} of 40" in out
    assert "training robots (5, per robot): Leg-Acc" in out and "held-out robots (2, per robot): Leg-Acc" in out
    assert "om: stopped early (patience 1)" in err
    result = train_result(registered)
    assert (result["stopped"], result["epochs_run"], result["epochs"], result["best_epoch"], result["patience"]) == (
        "early_stopping",
        training.epochs_run,
        40,
        training.best_epoch,
        1,
    )
    assert result["train_metrics"]["count"] == 5 and result["metrics"]["count"] == 2
    assert result["stop_summary"] in out


def test_gallery_renders_the_given_robots(tiny, tmp_path):
    codes = tiny.robots().column("code").to_pylist()[:2]
    assert gallery_hook(tiny)(SimpleNamespace(correct_codes=codes), tmp_path) == {"gallery": GALLERY_FILE}
    assert (tmp_path / GALLERY_FILE).stat().st_size > 10_000
    assert render_gallery([], tiny, tmp_path / "none.png") is None


def test_train_state_can_follow_an_accuracy_that_rises_while_the_loss_turns_up():
    state = TrainState()
    history = [(3.0, 0.10), (2.0, 0.20), (2.4, 0.30), (2.6, 0.28), (2.8, 0.29)]
    for epoch, (val_loss, tot_acc) in enumerate(history, start=1):
        state.record(
            {"epoch": epoch, "val_loss": val_loss, "val_tot_acc": tot_acc},
            {"w": torch.full((1,), float(epoch))},
            {},
            patience=2,
            monitor="val_tot_acc",
        )
    assert state.best_epoch == 3 and state.best_val_loss == 2.4 and state.stopped_early
    assert torch.equal(state.best_model["w"], torch.full((1,), 3.0))


def test_the_leg_set_model_trains_and_keeps_its_symmetries_when_served(tiny, tmp_path):
    """legs through the same Ray Train loop: it fits its robots, and the model loaded back from
    the registry (weights and pooled moments) still answers a mirrored window exactly as the window."""
    from morphid.schemas.model_inputs import NUM_INPUTS, mirror_inputs

    registered = run_training(_config(tiny, tmp_path, architecture="legs", epochs=30, restore_best=False))
    predictor = Predictor.load(registered.path)
    fit = evaluate(predictor, tiny, registered.split().train).windows
    assert fit.leg_acc >= 0.9, fit
    norm = registered.card.normalisation
    rng = np.random.default_rng(0)
    windows = (rng.normal(size=(3, 32, NUM_INPUTS)) * norm.std + np.array(norm.mean)).astype(np.float32)
    for a, b in zip(predictor.log_probs(windows), predictor.log_probs(mirror_inputs(windows).astype(np.float32))):
        np.testing.assert_allclose(a, b, atol=1e-5)
