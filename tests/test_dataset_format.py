"""The dataset layout: write shards, commit, and read back with and without morphid."""

from __future__ import annotations

import dataclasses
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
import pyarrow.parquet as pq
import pytest
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.constants import NUM_FEATURES, SUBSTEPS_PER_STEP
from morphid.schemas.dataset_format import (
    INFO_PATH,
    ROBOTS_PATH,
    STATS_PATH,
    DatasetCounts,
    DatasetInfo,
    NotADatasetError,
    ShardIntegrityError,
    TrialRecord,
    column_array,
    parquet_write_options,
    robots_schema,
    shard_name,
    shard_path,
    table_features,
    table_inputs,
    trial_schema,
    validate_dataset_id,
)
from morphid.schemas.features import NUM_INPUTS
from morphid.schemas.generation import GenerateSpec
from morphid.schemas.morphology import RobotCode, sample_code
from morphid.schemas.seeding import Purpose, rng_for
from morphid.trainer.dataset import Dataset
from morphid.workers.shard_codec import result_from_json, result_to_json
from morphid.workers.shard_writer import FeatureMoments, commit_dataset, records_table, rows_to_table, write_shard
from morphid.workers.tasks import ShardResult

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
        gait_parameters=rng.uniform(-1, 1, (STEPS, 10)),
        targets=rng.uniform(-1, 1, (T, 12)),
        base_position=rng.normal(size=(T + 1, 3)),
        base_orientation=q / np.linalg.norm(q, axis=1, keepdims=True),
        joint_positions=rng.uniform(-1, 1, (T + 1, 12)),
    )


def robots_table(codes: list[RobotCode]) -> pa.Table:
    rows = [
        SimpleNamespace(
            robot_index=k,
            code=str(code),
            leg_class=code.labels.leg,
            joint_codes=code.labels.joints,
            rest_posture=np.full(12, 0.1 * k),
            rest_base_position=(0.0, 0.0, 0.2),
            rest_base_orientation=(0.0, 0.0, 0.0, 1.0),
            urdf_sha256="ab" * 32,
            posture_candidates_simulated=2,
            aborted_trials=0,
        )
        for k, code in enumerate(codes)
    ]
    return rows_to_table(rows, robots_schema())


def make_info(codes: list[RobotCode]) -> DatasetInfo:
    return DatasetInfo(
        generator_version="0.1.0",
        created_at=datetime(2025, 1, 2, tzinfo=UTC),
        dataset_id="unit-test.v1",
        physics={"time_step_s": 1 / 240},
        generation=GenerateSpec(robots=5, seed=7, babbling=BabblingSettings(trials=TRIALS, steps=STEPS)),
        counts=DatasetCounts(robots=len(codes), trials=len(codes) * TRIALS, rejected={"fell": 2}),
    )


def write_shards(root: Path, codes: list[RobotCode]):
    shards, records, start = [], [], 0
    for index, count in enumerate(ROBOTS_PER_SHARD):
        batch = [make_trial(codes[r], r, t) for r in range(start, start + count) for t in range(TRIALS)]
        shards.append(write_shard(batch, root / shard_path(shard_name(index))))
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
        "targets": [160, 12],
        "base_position": [161, 3],
        "base_orientation": [161, 4],
        "joint_positions": [161, 12],
    }
    assert schema.field("base_position").type.list_size == 161 * 3


def test_layout_and_info(committed) -> None:
    root = committed.root
    for rel in (INFO_PATH, ROBOTS_PATH, STATS_PATH, "data/shard-00000.parquet", "data/shard-00001.parquet"):
        assert (root / rel).is_file(), rel
    assert sorted(os.listdir(root / "data")) == ["shard-00000.parquet", "shard-00001.parquet"]  # no temp files
    info = json.loads((root / INFO_PATH).read_text())
    assert info["format_version"] == 1
    assert [s["name"] for s in info["shards"]] == ["shard-00000.parquet", "shard-00001.parquet"]
    assert [s["rows"] for s in info["shards"]] == [n * TRIALS for n in ROBOTS_PER_SHARD]
    assert [s["robots"] for s in info["shards"]] == list(ROBOTS_PER_SHARD)
    assert info["counts"] == {"robots": 5, "trials": 15, "rejected": {"fell": 2}, "dropped_for_falls": 0}
    assert info["splits"] == {}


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
    assert len(frame["targets"].iloc[0]) == T * 12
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
    assert "targets.list.element" in paths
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
    np.testing.assert_array_equal(column_array(trials, "targets")[4], committed.records[4].targets.astype(np.float32))
    np.testing.assert_array_equal(arrays["features"], table_inputs(trials))
    np.testing.assert_array_equal(arrays["features"][..., :NUM_FEATURES], table_features(trials))

    robots = dataset.robots()
    assert robots.schema.equals(robots_schema(), check_metadata=True)
    assert column_array(robots, "rest_posture").shape == (5, 12)

    tensors = dataset.torch_tensors()
    assert tuple(tensors["features"].shape) == (n, T, NUM_INPUTS)
    assert str(tensors["labels"].dtype) == "torch.int64"


def test_stats_match_the_features(committed) -> None:
    stats = Dataset.open(committed.root).stats()
    features = (
        Dataset.open(committed.root)
        .arrays()["features"][..., :NUM_FEATURES]
        .reshape(-1, NUM_FEATURES)
        .astype(np.float64)
    )
    assert stats.count == len(features)
    assert len(stats.names) == NUM_FEATURES
    np.testing.assert_allclose(stats.mean, features.mean(axis=0), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(stats.std, features.std(axis=0), rtol=1e-9, atol=1e-12)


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


def writers_moments(shards: list, records: list[TrialRecord]) -> list[FeatureMoments]:
    """What each shard's writer takes of it, through the JSON the coordinator keeps it in."""
    moments, start = [], 0
    for shard, count in zip(shards, ROBOTS_PER_SHARD):
        table = records_table([r for r in records if start <= r.robot_index < start + count])
        result = ShardResult(shard, [], {}, 0, moments=FeatureMoments.of(table))
        moments.append(result_from_json(json.loads(json.dumps(result_to_json(result)))).moments)
        start += count
    return moments


def test_a_commit_from_the_writers_moments_equals_one_that_reads_every_shard(tmp_path: Path, committed) -> None:
    """Bit for bit: the merged per-shard moments are the stats a full read-back gives."""
    codes = make_codes()
    shards, records = write_shards(tmp_path / "fast", codes)
    moments = writers_moments(shards, records)
    commit_dataset(tmp_path / "fast", make_info(codes), robots_table(codes), shards, moments)
    assert (tmp_path / "fast" / STATS_PATH).read_bytes() == (committed.root / STATS_PATH).read_bytes()


def test_a_commit_from_the_writers_moments_still_refuses_missing_resized_or_foreign_shards(tmp_path: Path) -> None:
    codes = make_codes()
    shards, records = write_shards(tmp_path, codes)
    moments = writers_moments(shards, records)
    (tmp_path / "data/shard-00001.parquet").unlink()
    with pytest.raises(ShardIntegrityError, match=re.escape("shard-00001.parquet is missing")):
        commit_dataset(tmp_path, make_info(codes), robots_table(codes), shards, moments)
    write_shards(tmp_path, codes)
    resized = [shards[0].model_copy(update={"bytes": shards[0].bytes + 1}), shards[1]]
    with pytest.raises(ShardIntegrityError, match=re.escape("shard-00000.parquet has")):
        commit_dataset(tmp_path, make_info(codes), robots_table(codes), resized, moments)
    others = robots_table(make_codes()[::-1])
    with pytest.raises(ValueError, match=re.escape("codes disagree with robots.parquet")):
        commit_dataset(tmp_path, make_info(codes), others, shards, moments)
    with pytest.raises(ValueError, match="1 shard moments for 2 shards"):
        commit_dataset(tmp_path, make_info(codes), robots_table(codes), shards, moments[:1])
    assert not (tmp_path / INFO_PATH).exists()


def test_trial_record_checks_shapes() -> None:
    good = make_trial(make_codes()[0], 0, 0)
    with pytest.raises(ValueError, match=r"base_position must have shape \(33, 3\)"):
        dataclasses.replace(good, base_position=np.zeros((T, 3)))
    assert good.labels == RobotCode.parse(good.code).labels
    assert good.steps == STEPS


def test_ray_dataset_reads_the_listed_shards(committed, ray_local) -> None:
    assert Dataset.open(committed.root).ray_dataset().count() == sum(ROBOTS_PER_SHARD) * TRIALS


def test_file_uri_roots(tmp_path: Path) -> None:
    codes = make_codes()
    shards, _ = write_shards(tmp_path, codes)
    commit_dataset(tmp_path.as_uri(), make_info(codes), robots_table(codes), shards)
    dataset = Dataset.open(tmp_path.as_uri(), verify=True)
    assert dataset.trials(["robot_index"]).num_rows == sum(ROBOTS_PER_SHARD) * TRIALS
