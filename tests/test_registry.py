"""The model registry: atomic versions, safe names, and models that load and predict
exactly as they were saved."""

import threading
from datetime import UTC, datetime

import numpy as np
import pytest
import torch
from morphid.schemas.model_inputs import FEATURE_NAMES, NUM_INPUTS
from morphid.schemas.morphology import HEAD_NAMES, LEG_PAIRS, UNORDERED_LEG_PAIRS, RobotCode
from morphid.trainer.models import ARCHITECTURES, HEAD_SIZES, build_model
from morphid.trainer.predict import Predictor, save_weights
from morphid.trainer.registry import (
    ArchitectureCard,
    DatasetRef,
    FeatureCard,
    LabelCard,
    ModelCard,
    ModelNotFoundError,
    ModelRegistry,
    NormalisationCard,
    SplitCard,
    TrainingCard,
)

WINDOW = 32
MEAN, STD = np.linspace(-1, 1, NUM_INPUTS), np.linspace(0.5, 2, NUM_INPUTS)


def _card(name: str, version: int, architecture: str = "om", width: int = 16) -> ModelCard:
    return ModelCard(
        name=name,
        version=version,
        created_at=datetime.now(UTC),
        package_version="test",
        architecture=ArchitectureCard(
            name=architecture,
            label=ARCHITECTURES[architecture].label,
            width=width,
            window=WINDOW,
            dropout=0.3,
            columns=list(ARCHITECTURES[architecture].columns),
        ),
        features=FeatureCard(names=list(FEATURE_NAMES), window=WINDOW, steps=2, substeps_per_step=16),
        normalisation=NormalisationCard(mean=list(MEAN), std=list(STD), count=1),
        labels=LabelCard(
            heads=list(HEAD_NAMES),
            head_sizes=list(HEAD_SIZES),
            leg_pairs=list(LEG_PAIRS),
            unordered_leg_pairs=list(UNORDERED_LEG_PAIRS),
        ),
        dataset=DatasetRef(id="d", sha256="0" * 64, root="/nowhere", robots=3, trials=3),
        split=SplitCard(seed=0, test_fraction=0.2, val_fraction=0.1, robots={"train": 1, "val": 1, "test": 1}),
        training=TrainingCard(
            config={}, epochs_run=1, best_epoch=1, best_val_loss=1.0, stopped_early=False, resumed_at=[], seconds=0.0
        ),
        metrics={},
    )


def _trained_model(architecture: str):
    """A model with non-default weights and BatchNorm statistics, as after training."""
    torch.manual_seed(3)
    model = build_model(architecture, 16, WINDOW, MEAN, STD, dropout=0.3)
    model.train()
    with torch.no_grad():
        for _ in range(3):
            model(torch.randn(8, WINDOW, NUM_INPUTS) * 2 + 1)
    return model.eval()


def _writer(model, architecture="om"):
    def write(folder, version):
        save_weights(model, folder)
        return _card("m", version, architecture)

    return write


@pytest.mark.parametrize("architecture", sorted(ARCHITECTURES))
def test_a_registered_model_loads_and_predicts_identically(tmp_path, architecture):
    model = _trained_model(architecture)
    registered = ModelRegistry(tmp_path).publish("m", _writer(model, architecture))
    loaded = Predictor.load(registered.path)
    x = np.random.default_rng(0).normal(size=(5, WINDOW, NUM_INPUTS)).astype(np.float32)
    with torch.no_grad():
        expected = [torch.log_softmax(t, dim=1).numpy() for t in model(torch.from_numpy(x))]
    for a, b in zip(loaded.log_probs(x), expected):
        np.testing.assert_array_equal(a, b)
    prediction = loaded.predict_robot(x)
    assert str(RobotCode.from_labels(prediction.labels)) == prediction.code and prediction.windows == 5
    assert len(prediction.confidence) == 7 and all(0 < c <= 1 for c in prediction.confidence)
    assert loaded.latent(x).shape == (5, 16)


def test_versions_count_up_and_resolve(tmp_path):
    registry = ModelRegistry(tmp_path)
    model = _trained_model("om")
    assert [registry.publish("m", _writer(model)).version for _ in range(3)] == [1, 2, 3]
    assert registry.versions("m") == [1, 2, 3] and registry.names() == ["m"]
    assert registry.resolve("m").version == 3 and registry.resolve("m:2").version == 2
    assert registry.get("m", 1).card.version == 1
    for reference in ("m:9", "other", "m:x"):
        with pytest.raises(ModelNotFoundError):
            registry.resolve(reference)
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == ["1", "2", "3"]  # no staging left behind
    assert oct((tmp_path / "m" / "1").stat().st_mode & 0o777) == oct(0o755)


def test_concurrent_publishers_get_distinct_versions(tmp_path):
    registry, model = ModelRegistry(tmp_path), _trained_model("om")
    start, versions = threading.Barrier(4), []

    def publish():
        start.wait()
        versions.append(registry.publish("m", _writer(model)).version)

    threads = [threading.Thread(target=publish) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(versions) == [1, 2, 3, 4] == registry.versions("m")
    assert {registry.get("m", v).card.version for v in versions} == {1, 2, 3, 4}


def test_a_failed_write_leaves_no_version(tmp_path):
    registry = ModelRegistry(tmp_path)

    def broken(folder, version):
        (folder / "weights.pt").write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        registry.publish("m", broken)
    assert registry.versions("m") == [] and list((tmp_path / "m").iterdir()) == []


@pytest.mark.parametrize("name", ["../evil", "a/b", "", "UPPER", ".hidden", "a..b", "x" * 65])
def test_unsafe_names_never_touch_a_path(tmp_path, name):
    registry = ModelRegistry(tmp_path / "models")
    with pytest.raises(ValueError, match="model name"):
        registry.publish(name, _writer(_trained_model("om")))
    with pytest.raises(ValueError, match="model name"):
        registry.get(name)
    assert not any(tmp_path.rglob("*"))  # nothing was created, anywhere
