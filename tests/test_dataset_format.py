"""The dataset layout: write shards, commit, and read back with and without morphid."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
from datetime import UTC, datetime
from pathlib import Path
from types import SimpleNamespace

import duckdb
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.fs as pafs
import pyarrow.parquet as pq
import pytest
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.constants import NUM_FEATURES, SUBSTEPS_PER_STEP
from morphid.schemas.dataset_format import (
    RobotRow,
    TrialRecord,
    column_array,
    leaf_path,
    parquet_bytes,
    parquet_write_options,
    robots_schema,
    shard_name,
    table_features,
    table_inputs,
    trial_schema,
    validate_dataset_id,
)
from morphid.schemas.dataset_info import DatasetCounts, DatasetInfo, ShardInfo, trial_features_listing
from morphid.schemas.dataset_layout import (
    INFO_PATH,
    ROBOTS_PATH,
    DatasetLayout,
    NotADatasetError,
    ShardIntegrityError,
    shard_path,
)
from morphid.schemas.generation import GenerateSpec
from morphid.schemas.model_inputs import NUM_INPUTS
from morphid.schemas.morphology import RobotCode, sample_code
from morphid.schemas.seeding import Purpose, rng_for
from morphid.trainer.dataset import Dataset
from morphid.workers.shard_codec import result_from_json, result_to_json
from morphid.workers.shard_writer import commit_dataset, records_table, rows_to_table, write_shard
from morphid.workers.tasks import ShardResult
from pyarrow._fs import _MockFileSystem

from bench.scale_bytes import as_format_2, as_format_3

STEPS = 2
T = STEPS * SUBSTEPS_PER_STEP
TRIALS = 3
ROBOTS_PER_SHARD = (2, 3)  # robots 0-1 in shard 0, robots 2-4 in shard 1


def make_codes() -> list[RobotCode]:
    return [sample_code(rng_for(7, Purpose.SAMPLING, k)) for k in range(sum(ROBOTS_PER_SHARD))]


def make_trial(code: RobotCode, robot_index: int, trial: int) -> TrialRecord:
    rng = rng_for(11, Purpose.BABBLING, robot_index, trial)
    q = rng.normal(size=(T + 1, 4))
    return TrialRecord(
        code=str(code),
        robot_index=robot_index,
        trial=trial,
        gait_parameters=rng.uniform(-1, 1, (STEPS, 10)).astype(np.float32),
        rest_targets=rng.uniform(-0.5, 0.5, 12).astype(np.float32),
        base_position=rng.normal(size=(T + 1, 3)),
        base_orientation=q / np.linalg.norm(q, axis=1, keepdims=True),
        joint_positions=rng.uniform(-1, 1, (T + 1, 12)),
    )


def robot_rows(codes: list[RobotCode]) -> list[RobotRow]:
    return [
        RobotRow(
            robot_index=k,
            code=str(code),
            leg_class=code.labels.leg,
            joint_codes=code.labels.joints,
            rest_posture=(0.1 * k,) * 12,
            rest_base_position=(0.0, 0.0, 0.2),
            rest_base_orientation=(0.0, 0.0, 0.0, 1.0),
            urdf_sha256="ab" * 32,
            posture_candidates_simulated=2,
            aborted_trials=0,
        )
        for k, code in enumerate(codes)
    ]


def robots_table(codes: list[RobotCode]) -> pa.Table:
    return rows_to_table(robot_rows(codes), robots_schema())


def make_info(codes: list[RobotCode]) -> DatasetInfo:
    return DatasetInfo(
        generator_version="0.1.0",
        created_at=datetime(2025, 1, 2, tzinfo=UTC),
        dataset_id="unit-test.v1",
        physics={"time_step_s": 1 / 240},
        generation=GenerateSpec(robots=5, seed=7, babbling=BabblingSettings(trials=TRIALS, steps=STEPS)),
        counts=DatasetCounts(robots=len(codes), trials=len(codes) * TRIALS, rejected={"fell": 2}),
    )


def write_shards(root: Path | str, codes: list[RobotCode], filesystem: pafs.FileSystem | None = None):
    shards, records, start = [], [], 0
    for index, count in enumerate(ROBOTS_PER_SHARD):
        batch = [make_trial(codes[r], r, t) for r in range(start, start + count) for t in range(TRIALS)]
        shards.append(write_shard(batch, root, shard_name(index), filesystem))
        records += batch
        start += count
    return shards, records


@pytest.fixture
def committed(tmp_path: Path):
    codes = make_codes()
    shards, records = write_shards(tmp_path, codes)
    info = commit_dataset(tmp_path, make_info(codes), robots_table(codes), shards)
    return SimpleNamespace(root=tmp_path, codes=codes, records=records, shards=shards, info=info)


def test_names_and_ids() -> None:
    assert shard_name(0) == "shard-00000.parquet"
    assert shard_path(shard_name(12)) == "data/shard-00012.parquet"
    assert validate_dataset_id("run-1.small_a") == "run-1.small_a"
    for bad in ("../etc", "Upper", "a..b", "", "-x", "a/b", "x" * 65, "ok\n"):
        with pytest.raises(ValueError, match="dataset id"):
            validate_dataset_id(bad)
    with pytest.raises(ValueError, match="shard name"):
        shard_path("../info.json")


def test_schema_shapes_in_field_metadata() -> None:
    schema = trial_schema(10)
    shapes = {f.name: json.loads(f.metadata[b"shape"]) for f in schema if f.metadata}
    assert shapes == {
        "joint_codes": [6],
        "gait_parameters": [10, 10],
        "rest_targets": [12],
        "base_position": [161, 3],
        "base_orientation": [161, 4],
        "joint_positions": [161, 12],
        "targets": [160, 12],
    }
    assert schema.field("base_position").type.list_size == 161 * 3


def test_layout_and_info(committed) -> None:
    root = committed.root
    for rel in (INFO_PATH, ROBOTS_PATH, "data/shard-00000.parquet", "data/shard-00001.parquet"):
        assert (root / rel).is_file(), rel
    assert sorted(os.listdir(root / "meta")) == ["info.json", "robots.parquet"]  # no stats.json, no temp files
    assert sorted(os.listdir(root / "data")) == ["shard-00000.parquet", "shard-00001.parquet"]  # no temp files
    info = json.loads((root / INFO_PATH).read_text())
    assert info["format_version"] == 4
    assert [s["name"] for s in info["shards"]] == ["shard-00000.parquet", "shard-00001.parquet"]
    assert [s["rows"] for s in info["shards"]] == [n * TRIALS for n in ROBOTS_PER_SHARD]
    assert [s["robots"] for s in info["shards"]] == list(ROBOTS_PER_SHARD)
    assert info["counts"] == {"robots": 5, "trials": 15, "rejected": {"fell": 2}, "dropped_for_falls": 0}
    assert info["splits"] == {}


def test_info_lists_every_column_as_lerobot_features_do(committed) -> None:
    features = json.loads((committed.root / INFO_PATH).read_text())["features"]
    schema = pq.read_schema(committed.root / "data/shard-00000.parquet")
    assert list(features) == schema.names
    for field in schema:  # the shape a user reshapes with is the one the file carries
        assert features[field.name]["shape"] == (json.loads(field.metadata[b"shape"]) if field.metadata else [])
    joints = [f"leg{k}_joint{i}" for k in range(1, 5) for i in range(1, 4)]
    assert features["joint_positions"] == {
        "dtype": "float32",
        "shape": [T + 1, 12],
        "unit": "rad",
        "names": {"substep": None, "joint": joints},
    }
    assert features["targets"]["shape"] == [T, 12] and features["targets"]["names"]["joint"] == joints
    assert features["base_position"]["names"] == {"substep": None, "axis": ["x", "y", "z"]}
    assert features["base_position"]["unit"] == "m"
    assert features["base_orientation"]["names"] == {"substep": None, "component": ["qx", "qy", "qz", "qw"]}
    assert features["code"] == {"dtype": "string", "shape": [], "unit": None, "names": None}
    assert {name: f.model_dump() for name, f in trial_features_listing(STEPS).items()} == features


def test_plain_pyarrow_reads_and_reshapes(committed) -> None:
    table = pq.read_table(committed.root / "data/shard-00001.parquet")
    assert table.schema.equals(trial_schema(STEPS), check_metadata=True)
    assert table.num_rows == ROBOTS_PER_SHARD[1] * TRIALS
    field = table.schema.field("base_position")
    shape = json.loads(field.metadata[b"shape"])
    assert shape == [T + 1, 3]
    flat = table.column("base_position").combine_chunks().flatten().to_numpy()
    assert flat.dtype == np.float32
    first = committed.records[ROBOTS_PER_SHARD[0] * TRIALS]
    np.testing.assert_array_equal(flat.reshape(-1, *shape)[0], first.base_position.astype(np.float32))
    assert table.column("trial").type == pa.int16()
    assert table.column("leg_class").type == pa.int8()
    assert table.column("robot_index").to_pylist()[0] == ROBOTS_PER_SHARD[0]


def test_pandas_and_duckdb_read(committed) -> None:
    frame = pd.read_parquet(committed.root / "data/shard-00000.parquet")
    assert len(frame) == ROBOTS_PER_SHARD[0] * TRIALS
    assert len(frame["gait_parameters"].iloc[0]) == STEPS * 10
    robots = pd.read_parquet(committed.root / ROBOTS_PATH)
    assert robots["code"].tolist() == [str(c) for c in committed.codes]
    count = duckdb.sql(f"select count(*) from '{committed.root}/data/*.parquet'").fetchall()[0][0]
    assert count == sum(ROBOTS_PER_SHARD) * TRIALS
    legs = duckdb.sql(
        f"select distinct robot_index, leg_class from '{committed.root}/data/*.parquet' order by robot_index"
    ).fetchall()
    assert legs == [(k, c.labels.leg) for k, c in enumerate(committed.codes)]


def test_zstd_byte_stream_split_and_no_float_dictionary(committed) -> None:
    for rel in ("data/shard-00000.parquet", ROBOTS_PATH):
        metadata = pq.ParquetFile(committed.root / rel).metadata
        schema = pq.read_schema(committed.root / rel)
        floats = set(parquet_write_options(schema)["use_byte_stream_split"])
        group = metadata.row_group(0)
        paths = [group.column(i).path_in_schema for i in range(group.num_columns)]
        assert floats and floats <= set(paths)
        for i, path in enumerate(paths):
            column = group.column(i)
            assert column.compression == "ZSTD", path
            if path in floats:
                assert "BYTE_STREAM_SPLIT" in column.encodings, path
                assert "RLE_DICTIONARY" not in column.encodings, path
    group = pq.ParquetFile(committed.root / "data/shard-00000.parquet").metadata.row_group(0)
    paths = [group.column(i).path_in_schema for i in range(group.num_columns)]
    assert paths == [leaf_path(f) for f in trial_schema(STEPS)]  # the recording and targets plain, nothing coded
    assert "RLE_DICTIONARY" in group.column(paths.index("code")).encodings


def test_dataset_class(committed) -> None:
    dataset = Dataset.open(committed.root, verify=True)
    assert dataset.info == committed.info
    n = sum(ROBOTS_PER_SHARD) * TRIALS
    arrays = dataset.arrays()
    assert arrays["features"].shape == (n, T, NUM_INPUTS)
    assert arrays["features"].dtype == np.float32
    assert arrays["labels"].shape == (n, 7)
    assert arrays["labels"].dtype == np.int64
    assert arrays["robot_index"].dtype == np.int64
    expected_labels = [[r.labels.leg, *r.labels.joints] for r in committed.records]
    np.testing.assert_array_equal(arrays["labels"], expected_labels)
    np.testing.assert_array_equal(arrays["robot_index"], [r.robot_index for r in committed.records])
    assert arrays["code"] == [r.code for r in committed.records]

    trials = dataset.trials()
    assert trials.num_rows == n
    assert trials.schema.equals(trial_schema(STEPS), check_metadata=True)
    for name in ("targets", "joint_positions", "base_orientation"):  # bit for bit what was recorded
        recorded = np.stack([getattr(r, name) for r in committed.records]).astype(np.float32)
        np.testing.assert_array_equal(column_array(trials, name).view(np.uint32), recorded.view(np.uint32))
    np.testing.assert_array_equal(arrays["features"], table_inputs(trials))
    np.testing.assert_array_equal(arrays["features"][..., :NUM_FEATURES], table_features(trials))

    robots = dataset.robots()
    assert robots.schema.equals(robots_schema(), check_metadata=True)
    assert column_array(robots, "rest_posture").shape == (5, 12)


def test_a_dataset_written_with_stats_json_still_opens(committed) -> None:
    """Datasets committed before meta/stats.json was dropped hold one; it is ignored."""
    (committed.root / "meta" / "stats.json").write_text(json.dumps({"count": 1, "mean": [0.0], "std": [1.0]}))
    dataset = Dataset.open(committed.root, verify=True)
    assert dataset.info == committed.info and dataset.trials().num_rows == sum(ROBOTS_PER_SHARD) * TRIALS


def test_reader_ignores_files_not_listed(committed) -> None:
    stray = committed.root / "data/shard-00002.parquet"
    stray.write_bytes((committed.root / "data/shard-00000.parquet").read_bytes())
    dataset = Dataset.open(committed.root)
    assert dataset.trials().num_rows == sum(ROBOTS_PER_SHARD) * TRIALS
    assert len(dataset.shard_paths()) == 2


def test_corrupted_shard_fails_verification(committed) -> None:
    path = committed.root / "data/shard-00001.parquet"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    Dataset.open(committed.root)  # opening without verify reads only meta
    with pytest.raises(ShardIntegrityError, match=r"shard shard-00001.parquet fails sha256 verification"):
        Dataset.open(committed.root, verify=True)


def test_missing_info_is_not_a_dataset(tmp_path: Path) -> None:
    codes = make_codes()
    write_shards(tmp_path, codes)  # shards without a commit are not a dataset
    with pytest.raises(NotADatasetError, match="not a committed morphid dataset"):
        Dataset.open(tmp_path)


def test_commit_refuses_a_wrong_sha(tmp_path: Path) -> None:
    codes = make_codes()
    shards, _ = write_shards(tmp_path, codes)
    shards[0] = shards[0].model_copy(update={"sha256": "0" * 64})
    with pytest.raises(ShardIntegrityError, match=re.escape("shard-00000.parquet fails sha256 verification")):
        commit_dataset(tmp_path, make_info(codes), robots_table(codes), shards)
    assert not (tmp_path / INFO_PATH).exists()


def test_commit_refuses_a_missing_shard_and_wrong_counts(tmp_path: Path) -> None:
    codes = make_codes()
    shards, _ = write_shards(tmp_path, codes)
    (tmp_path / "data/shard-00001.parquet").unlink()
    with pytest.raises(ShardIntegrityError, match=re.escape("shard-00001.parquet is missing")):
        commit_dataset(tmp_path, make_info(codes), robots_table(codes), shards)
    info = make_info(codes)
    wrong = info.model_copy(update={"counts": DatasetCounts(robots=5, trials=99)})
    with pytest.raises(ValueError, match="counts say 5 robots and 99 trials"):
        commit_dataset(tmp_path, wrong, robots_table(codes), shards[:1])
    assert not (tmp_path / INFO_PATH).exists()


def test_a_commit_trusting_the_writers_hashes_still_refuses_missing_resized_or_foreign_shards(
    tmp_path: Path,
) -> None:
    codes = make_codes()
    shards, _ = write_shards(tmp_path, codes)
    (tmp_path / "data/shard-00001.parquet").unlink()
    with pytest.raises(ShardIntegrityError, match=re.escape("shard-00001.parquet is missing")):
        commit_dataset(tmp_path, make_info(codes), robots_table(codes), shards, hashed_by_writers=True)
    write_shards(tmp_path, codes)
    resized = [shards[0].model_copy(update={"bytes": shards[0].bytes + 1}), shards[1]]
    with pytest.raises(ShardIntegrityError, match=re.escape("shard-00000.parquet has")):
        commit_dataset(tmp_path, make_info(codes), robots_table(codes), resized, hashed_by_writers=True)
    others = robots_table(make_codes()[::-1])
    with pytest.raises(ValueError, match=re.escape("codes disagree with robots.parquet")):
        commit_dataset(tmp_path, make_info(codes), others, shards, hashed_by_writers=True)
    assert not (tmp_path / INFO_PATH).exists()
    commit_dataset(tmp_path, make_info(codes), robots_table(codes), shards, hashed_by_writers=True)
    assert DatasetLayout.at(tmp_path).is_committed()


def test_a_stored_shard_result_round_trips_and_old_ones_still_decode(committed) -> None:
    """The coordinator keeps results as JSON; rows written before `moments` was dropped
    carry that key, and must still decode after an upgrade."""
    result = ShardResult(committed.shards[0], robot_rows(committed.codes[:2]), {"fell": 1}, 2, 1.5, "node")
    stored = json.loads(json.dumps(result_to_json(result)))
    assert result_from_json(stored) == result
    assert result_from_json({**stored, "moments": {"count": 3, "mean": [0.0], "m2": [0.0]}}) == result


def test_robot_row_is_the_definition_of_robots_parquet() -> None:
    assert robots_schema().names == [f.name for f in dataclasses.fields(RobotRow)]
    assert robots_schema().field("rest_posture").metadata == {b"shape": b"[12]"}


def test_trial_record_checks_shapes() -> None:
    good = make_trial(make_codes()[0], 0, 0)
    with pytest.raises(ValueError, match=r"base_position must have shape \(33, 3\)"):
        dataclasses.replace(good, base_position=np.zeros((T, 3)))
    assert good.labels == RobotCode.parse(good.code).labels
    assert good.steps == STEPS


@pytest.mark.parametrize("name", ["joint_positions", "base_orientation", "targets"])
def test_a_shard_writer_refuses_a_recording_or_targets_that_are_not_finite(tmp_path: Path, name: str) -> None:
    table = records_table([make_trial(make_codes()[0], 0, 0)])
    values = column_array(table, name).copy()
    values[0, 3, 2] = np.nan
    field = table.schema.field(name)
    table = table.set_column(
        table.schema.get_field_index(name),
        field,
        pa.FixedSizeListArray.from_arrays(values.reshape(-1), type=field.type),
    )
    with pytest.raises(ValueError, match=rf"{name} contains NaN or inf \(first at index \(0, 3, 2\)\)"):
        write_shard(table, tmp_path, shard_name(0))
    with pytest.raises(ValueError, match=r"lack the columns \['targets'\]"):
        write_shard(table.drop_columns(["targets"]), tmp_path, shard_name(0))


def test_ray_dataset_reads_the_listed_shards(committed, ray_local) -> None:
    dataset = Dataset.open(committed.root)
    assert dataset.ray_dataset().count() == sum(ROBOTS_PER_SHARD) * TRIALS
    columns = ["robot_index", "trial", "targets", "joint_positions"]
    batch = dataset.ray_dataset(columns=columns).take_batch(100, batch_format="pyarrow")
    assert batch.column_names == columns
    expected = {(r.robot_index, r.trial): r for r in committed.records}
    for index, trial, targets, joints in zip(
        batch.column("robot_index").to_pylist(),
        batch.column("trial").to_pylist(),
        column_array(batch, "targets"),
        column_array(batch, "joint_positions"),
    ):
        np.testing.assert_array_equal(targets, expected[index, trial].targets)
        np.testing.assert_array_equal(joints, expected[index, trial].joint_positions.astype(np.float32))
    assert dataset.ray_dataset().take_batch(1, batch_format="pyarrow").column_names == trial_schema(STEPS).names


def _write_as_stored(table: pa.Table, root: Path, name: str) -> ShardInfo:
    """A shard written as an older morphid wrote it: the table's columns as they are."""
    buffer = parquet_bytes(table)
    DatasetLayout.at(root).write_shard(name, buffer)
    robots = len(set(table.column("robot_index").to_pylist()))
    return ShardInfo(
        name=name, rows=table.num_rows, robots=robots, sha256=hashlib.sha256(buffer).hexdigest(), bytes=buffer.size
    )


def _old_format(table: pa.Table, version: int, rng: np.random.Generator) -> tuple[pa.Table, dict[str, np.ndarray]]:
    """A trial_schema table as format `version` stored it, and the arrays a reader must give
    back: format 1's targets are not the gait's, so the test sees they are read from the
    file; formats 2 and 3 must recompute the ones commanded and decode the recording."""
    expected = {name: column_array(table, name) for name in ("targets", "joint_positions", "base_orientation")}
    if version == 2:
        return as_format_2(table), expected
    if version == 3:
        return as_format_3(table), expected
    expected["targets"] = rng.uniform(-1, 1, (table.num_rows, T, 12)).astype(np.float32)
    field = table.schema.field("targets")
    values = pa.FixedSizeListArray.from_arrays(pa.array(expected["targets"].reshape(-1)), type=field.type)
    table = table.drop_columns(["rest_targets", "targets"]).append_column(field, values)
    return table, expected


@pytest.mark.parametrize("version", [1, 2, 3])
def test_a_dataset_of_an_older_format_still_reads(tmp_path: Path, ray_local, version: int) -> None:
    """Format 1 shards held the targets but no rest posture, format 2 the plain recordings
    without the targets, format 3 the joints and w coded; a reader gives every one the
    recording and the targets, bit for bit, taking what a file holds from the file."""
    codes, shards, expected, start = make_codes(), [], [], 0
    rng = np.random.default_rng(version)
    for index, count in enumerate(ROBOTS_PER_SHARD):
        table = records_table([make_trial(codes[r], r, t) for r in range(start, start + count) for t in range(TRIALS)])
        old, arrays = _old_format(table, version, rng)
        shards.append(_write_as_stored(old, tmp_path, shard_name(index)))
        expected.append(arrays)
        start += count
    info = DatasetInfo.model_validate(make_info(codes).model_dump() | {"format_version": version, "features": {}})
    commit_dataset(tmp_path, info, robots_table(codes), shards)

    dataset = Dataset.open(tmp_path, verify=True)
    assert dataset.info.format_version == version and dataset.info.features == {}  # listed from format 4 on
    names = list(expected[0])
    trials = dataset.trials(names)
    for name in names:
        recorded = np.concatenate([e[name] for e in expected])
        np.testing.assert_array_equal(column_array(trials, name).view(np.uint32), recorded.view(np.uint32))
    assert dataset.arrays()["features"].shape == (sum(ROBOTS_PER_SHARD) * TRIALS, T, NUM_INPUTS)
    batch = dataset.ray_dataset(columns=["robot_index", "trial", *names]).take_batch(100, batch_format="pyarrow")
    assert batch.column_names == ["robot_index", "trial", *names]
    order = np.lexsort((column_array(batch, "trial"), column_array(batch, "robot_index")))  # Ray may reorder shards
    for name in names:
        np.testing.assert_array_equal(column_array(batch, name)[order], column_array(trials, name))


def test_a_format_version_this_morphid_cannot_read_is_refused(committed) -> None:
    info = json.loads((committed.root / INFO_PATH).read_text())
    (committed.root / INFO_PATH).write_text(json.dumps(info | {"format_version": 5}))
    with pytest.raises(ValueError, match="format_version 5"):
        Dataset.open(committed.root)


def test_file_uri_roots(tmp_path: Path) -> None:
    codes = make_codes()
    shards, _ = write_shards(tmp_path, codes)
    commit_dataset(tmp_path.as_uri(), make_info(codes), robots_table(codes), shards)
    dataset = Dataset.open(tmp_path.as_uri(), verify=True)
    assert dataset.trials(["robot_index"]).num_rows == sum(ROBOTS_PER_SHARD) * TRIALS


@pytest.mark.parametrize(
    "filesystem",
    [
        pytest.param(lambda tmp: pafs.SubTreeFileSystem(str(tmp), pafs.LocalFileSystem()), id="subtree"),
        pytest.param(lambda tmp: _MockFileSystem(), id="in-memory"),
    ],
)
def test_a_dataset_behind_a_pyarrow_filesystem(tmp_path: Path, filesystem) -> None:
    """Written, committed, listed and read back through a filesystem that is not a local
    path, as a dataset on object storage would be."""
    fs, codes = filesystem(tmp_path), make_codes()
    shards, records = write_shards("datasets/remote", codes, fs)
    commit_dataset("datasets/remote", make_info(codes), robots_table(codes), shards, filesystem=fs)
    layout = DatasetLayout.at("datasets/remote", fs)
    assert layout.is_committed() and not DatasetLayout.at("datasets/other", fs).is_committed()
    dataset = Dataset.open("datasets/remote", filesystem=fs, verify=True)
    assert dataset.shard_paths() == [
        "datasets/remote/data/shard-00000.parquet",
        "datasets/remote/data/shard-00001.parquet",
    ]
    np.testing.assert_array_equal(dataset.arrays()["robot_index"], [r.robot_index for r in records])
    assert dataset.robots().column("code").to_pylist() == [str(c) for c in codes]
    names = {info.base_name for info in fs.get_file_info(pafs.FileSelector("datasets/remote", recursive=True))}
    assert not any(name.endswith(".tmp") for name in names)
