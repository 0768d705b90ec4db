"""Generation on a real local Ray with real PyBullet: few robots, short trials."""

import collections

import duckdb
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import ray.data
from morphid.schemas.dataset_format import column_array, field_shape
from morphid.schemas.dataset_layout import DATA_DIR
from morphid.schemas.generation import GenerateSpec
from morphid.schemas.model_inputs import NUM_INPUTS, trial_features, trial_inputs
from morphid.services.cli import main
from morphid.trainer.dataset import Dataset
from morphid.workers.generate import DatasetExistsError, run_generation
from pydantic import ValidationError

from tests.faults import crashing_ray

SPEC = GenerateSpec(robots=4, seed=3, shard_size=2, babbling={"trials": 2, "steps": 2})


@pytest.fixture(scope="module")
def two_workers(ray_local, tmp_path_factory):
    root = tmp_path_factory.mktemp("gen") / "two"
    run_generation(SPEC, str(root), "two", max_in_flight=2)
    return Dataset.open(root, verify=True)


def test_dataset_reads_without_morphid(two_workers):
    root = two_workers.root
    table = pq.read_table(f"{root}/{DATA_DIR}")
    assert table.num_rows == 4 * 2
    assert field_shape(table.schema.field("base_position")) == (2 * 16 + 1, 3)
    assert table.schema.field("rest_targets").type.value_type == "float"
    count = duckdb.sql(f"select count(distinct robot_index) from '{root}/{DATA_DIR}/*.parquet'").fetchall()[0][0]
    assert count == 4
    # the joint angles are numbers to DuckDB: leg 1's joint 1 (dimension 0 of 12) at sub-steps 0 and 1, in rad
    angles = duckdb.sql(
        f"select joint_positions[1], joint_positions[1 + 12] from '{root}/{DATA_DIR}/*.parquet'"
    ).fetchall()
    assert len(angles) == 8 and all(isinstance(a, float) for row in angles for a in row)
    robots = pq.read_table(f"{root}/meta/robots.parquet").to_pandas()
    assert sorted(robots.robot_index) == [0, 1, 2, 3]


RECORDING = ("joint_positions", "base_position", "base_orientation", "targets")


def _pyarrow(root: str) -> dict[str, np.ndarray]:
    table = pq.read_table(f"{root}/{DATA_DIR}", columns=["robot_index", "trial", *RECORDING])
    return {name: np.stack(table.column(name).to_numpy(zero_copy_only=False)) for name in table.column_names}


def _duckdb(root: str) -> dict[str, np.ndarray]:
    rows = duckdb.sql(f"select robot_index, trial, {', '.join(RECORDING)} from '{root}/{DATA_DIR}/*.parquet'")
    return {name: np.stack(values) for name, values in rows.fetchnumpy().items()}


def _pandas(root: str) -> dict[str, np.ndarray]:
    frame = pd.read_parquet(f"{root}/{DATA_DIR}", columns=["robot_index", "trial", *RECORDING])
    return {name: np.stack(frame[name].to_numpy()) for name in frame.columns}


def _ray_data(root: str) -> dict[str, np.ndarray]:
    dataset = ray.data.read_parquet(f"{root}/{DATA_DIR}").select_columns(["robot_index", "trial", *RECORDING])
    return {name: np.stack(values) for name, values in dataset.take_batch(100, batch_format="numpy").items()}


@pytest.mark.parametrize("read", [_pyarrow, _duckdb, _pandas, _ray_data], ids=lambda read: read.__name__.strip("_"))
def test_tools_without_morphid_read_the_recording_and_targets_bit_for_bit(two_workers, read):
    """What a user's own tool reads, reshaped with info.json's features, is what
    Dataset.trials gives, to the bit: float32 numbers, nothing to decode."""
    columns = read(two_workers.root)
    trials = two_workers.trials(["robot_index", "trial", *RECORDING])
    order = np.lexsort((columns["trial"], columns["robot_index"]))  # a tool may read the shards in any order
    expected = np.lexsort((column_array(trials, "trial"), column_array(trials, "robot_index")))
    for name in RECORDING:
        shape = two_workers.info.features[name].shape
        assert columns[name].dtype == np.float32, name
        values = columns[name][order].reshape(-1, *shape)
        np.testing.assert_array_equal(values.view(np.uint32), column_array(trials, name)[expected].view(np.uint32))


def test_shapes_dtypes_and_features(two_workers):
    arrays = two_workers.arrays()
    assert arrays["features"].shape == (8, 32, NUM_INPUTS) and arrays["features"].dtype == np.float32
    assert arrays["labels"].shape == (8, 7)
    trials = two_workers.trials()
    raw = {
        name: np.stack(trials.column(name).to_numpy(zero_copy_only=False))
        for name in ("targets", "base_position", "base_orientation", "joint_positions")
    }
    shapes = {"targets": (32, 12), "base_position": (33, 3), "base_orientation": (33, 4), "joint_positions": (33, 12)}
    recorded = [raw[k].reshape(-1, *shapes[k]) for k in shapes]
    np.testing.assert_array_equal(arrays["features"], trial_inputs(*recorded))
    np.testing.assert_array_equal(arrays["features"][..., :30], trial_features(*recorded))
    # the robots really moved: joint positions change and the commanded targets vary
    assert np.ptp(arrays["features"][:, :, 18:30], axis=1).max() > 0.1
    info = two_workers.info
    assert info.counts.robots == 4 and info.counts.trials == 8


def test_same_seed_same_arrays_with_one_worker(two_workers, tmp_path):
    run_generation(SPEC, str(tmp_path / "one"), "one", max_in_flight=1)
    one = Dataset.open(tmp_path / "one", verify=True).arrays()
    two = two_workers.arrays()
    np.testing.assert_array_equal(one["features"], two["features"])
    np.testing.assert_array_equal(one["labels"], two["labels"])
    assert one["code"] == two["code"]


def test_worker_killed_mid_shard_is_retried_without_loss_or_duplicates(two_workers, tmp_path):
    """The worker writing shard 1 dies as it starts babbling its second robot."""
    babbled = collections.Counter()  # per worker process: calls by shard

    def second_robot_of_shard_1(robot, posture, settings, seed, address, **named) -> bool:
        babbled[address[0]] += 1
        return address[0] == 1 and babbled[1] == 2

    with crashing_ray("morphid.workers.tasks", "babble_robot", second_robot_of_shard_1, tmp_path / "crashed"):
        run_generation(SPEC, str(tmp_path / "crash"), "crash")
    assert (tmp_path / "crashed").exists(), "the fault was not injected"
    survived = Dataset.open(tmp_path / "crash", verify=True)
    robots = survived.robots().to_pandas()
    assert sorted(robots.robot_index) == [0, 1, 2, 3]
    assert robots.code.is_unique
    np.testing.assert_array_equal(survived.arrays()["features"], two_workers.arrays()["features"])


def test_an_existing_dataset_is_never_overwritten(two_workers):
    with pytest.raises(DatasetExistsError):
        run_generation(SPEC, str(two_workers.root), "two")


@pytest.mark.parametrize(
    "spec, field",
    [
        ({"robots": 0}, "robots"),
        ({"robots": 2, "babbling": {"trials": 0}}, "babbling.trials"),
        ({"robots": 2, "colour": "red"}, "colour"),
        ({"robots": 2, "babbling": {"gait_ranges": [[1.0, 0.0]] * 10}}, "babbling.gait_ranges"),
        ({"robots": 2, "babbling": {"gait_ranges": [[0.0, 1.0]] * 9}}, "babbling.gait_ranges"),
    ],
)
def test_invalid_settings_are_rejected_naming_the_field(spec, field):
    with pytest.raises(ValidationError) as error:
        GenerateSpec.model_validate(spec)
    assert field in {".".join(map(str, e["loc"][: field.count(".") + 1])) for e in error.value.errors()}


def test_cli_rejects_bad_settings_before_any_work(tmp_path, capsys):
    assert main(["generate", "--robots", "0", "--out", str(tmp_path / "x")]) == 2
    assert "robots" in capsys.readouterr().err
    assert main(["generate", "--robots", "2", "--trials", "0", "--out", str(tmp_path / "x")]) == 2
    assert "babbling.trials" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
