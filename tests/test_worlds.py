"""Randomised worlds: generation draws each robot's dynamics, readers add sensor artefacts,
identify is scored per world bucket. Real PyBullet and a real local Ray, tiny jobs."""

import hashlib
import json
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.dataset_format import WORLD_COLUMNS, array_field, column_array
from morphid.schemas.generation import GenerateSpec, plan_shards
from morphid.schemas.noise import NoiseModel
from morphid.schemas.world import NOMINAL, DynamicsRanges, SensorModel, robot_dynamics
from morphid.services.cli import main
from morphid.services.world_buckets import world_metrics
from morphid.trainer.data import _SplitWindows
from morphid.trainer.dataset import MODEL_COLUMNS, Dataset
from morphid.workers.babbling import babble_in_world
from morphid.workers.generate import commit, run_generation
from morphid.workers.sampling import take_accepted
from morphid.workers.sim import PhysicsSession
from morphid.workers.tasks import rollout_shard, sample_shard
from pydantic import ValidationError

WORLD = DynamicsRanges(
    ground_friction={"low": 0.6, "high": 1.5},
    foot_friction={"low": 0.6, "high": 1.5},
    mass_scale={"low": 0.8, "high": 1.2},
    motor_force={"low": 0.7, "high": 1.0},
    motor_speed={"low": 0.8, "high": 1.2},
)
TINY = {"robots": 3, "seed": 5, "shard_size": 2, "babbling": {"trials": 1, "steps": 1}}
# What a fixed-world job of this spec writes: each file's schema and values, digested. The files' bytes were
# pinned at commit e45f728 (before worlds could vary) until a fresh install on 2026-12-25 wrote other bytes at
# that commit too: the bytes carry the Parquet writer's version (pyarrow 24-27 each write their own), and those
# recorded could no longer be reproduced. The content digest reads the same under pyarrow 24 and 27; it was
# taken then (pyarrow 27.0.0, pybullet 3.2.7, numpy 2.4.6).
GOLDEN_SPEC = GenerateSpec(robots=2, seed=5, shard_size=2, babbling={"trials": 1, "steps": 1})
GOLDEN_CONTENT_SHA256 = {
    "data/shard-00000.parquet": "a0686ad605ecc3e2bd53fbbeef34fbd8127a797bf250722c8697643dee276cf3",
    "meta/robots.parquet": "8415bb30f849e85293220be4b832b7f9e29bde28afc97be9aff674fb32ff8337",
}


def _sha256(root, relative: str) -> str:
    return hashlib.sha256((root / relative).read_bytes()).hexdigest()


def _content_sha256(root, relative: str) -> str:
    """A Parquet file's schema and values, whichever writer wrote them."""
    table = pq.read_table(root / relative)
    text = str(table.schema.remove_metadata()) + json.dumps(table.to_pylist(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def test_the_fixed_world_writes_the_same_content_as_before(tmp_path):
    results = [
        rollout_shard(sample_shard(p, GOLDEN_SPEC.seed), GOLDEN_SPEC.babbling, str(tmp_path))
        for p in plan_shards(GOLDEN_SPEC)
    ]
    info = commit(GOLDEN_SPEC, str(tmp_path), "golden", results)
    assert {name: _content_sha256(tmp_path, name) for name in GOLDEN_CONTENT_SHA256} == GOLDEN_CONTENT_SHA256
    assert not info.robot_features and info.generation.world is None


def test_a_robot_in_a_randomised_world_differs_from_the_nominal_one_and_equals_a_rerun():
    settings = BabblingSettings(trials=1, steps=1)
    with PhysicsSession() as session:
        [(draw, result)], _ = take_accepted(session, 1, seed=2, world=WORLD)
        dynamics = robot_dynamics(WORLD, 2, 0, draw)
        assert dynamics != NOMINAL and dynamics == robot_dynamics(WORLD, 2, 0, draw)

        def babbled(d):
            recording = babble_in_world(session, result.code, result.posture, settings, 2, (0, draw), d)
            return recording.truth.trials[0]

        changed, again, nominal = babbled(dynamics), babbled(dynamics), babbled(NOMINAL)
    for name in ("base_position", "base_orientation", "joint_positions"):
        np.testing.assert_array_equal(getattr(changed, name), getattr(again, name))
    assert not np.array_equal(changed.joint_positions, nominal.joint_positions)


@pytest.fixture(scope="module")
def randomised(ray_local, tmp_path_factory):
    spec = GenerateSpec(**TINY, world=WORLD)
    roots = {}
    for workers in (1, 2):
        roots[workers] = tmp_path_factory.mktemp("worlds") / f"w{workers}"
        run_generation(spec, str(roots[workers]), f"w{workers}", max_in_flight=workers)
    return roots


def test_a_randomised_job_stores_each_robots_world_and_the_ranges(randomised):
    dataset = Dataset.open(randomised[2], verify=True)
    robots = dataset.robots()
    assert set(WORLD_COLUMNS) <= set(robots.column_names) and robots.num_rows == 3
    friction = column_array(robots, "ground_friction")
    assert ((friction >= 0.6) & (friction <= 1.5)).all() and len(set(friction.tolist())) == 3
    assert column_array(robots, "mass_scales").shape == (3, 17)
    assert dataset.info.generation.world == WORLD
    assert set(dataset.info.robot_features) == set(WORLD_COLUMNS)
    assert dataset.info.robot_features["mass_scales"].names["link"][0] == "base"


def test_a_randomised_job_gives_the_same_bytes_on_one_and_two_workers(randomised):
    one, two = (Dataset.open(randomised[w]).info for w in (1, 2))
    assert [s.sha256 for s in one.shards] == [s.sha256 for s in two.shards]
    assert _sha256(randomised[1], "meta/robots.parquet") == _sha256(randomised[2], "meta/robots.parquet")


SENSORS = SensorModel(
    noise=NoiseModel.camera_and_encoders(), pose_delay_s=0.125, encoder_offset_std_rad=0.01, pose_drift_m=0.01
)


def test_sensor_artefacts_are_drawn_per_trial_when_reading_and_leave_the_shards(randomised):
    dataset = Dataset.open(randomised[1])
    truth, perfect = dataset.arrays(), dataset.arrays(SensorModel())
    seen, again = dataset.arrays(SENSORS), dataset.arrays(SENSORS)
    np.testing.assert_array_equal(perfect["features"], truth["features"])
    np.testing.assert_array_equal(seen["features"], again["features"])
    assert not np.array_equal(seen["features"], truth["features"])
    assert seen["labels"].tolist() == truth["labels"].tolist()
    Dataset.open(randomised[1], verify=True)  # the shards are untouched
    # training's windows see the same sensors: the split function draws what the reader draws
    windows = _SplitWindows(frozenset(truth["code"]), SENSORS, dataset.info.generation.seed)
    np.testing.assert_array_equal(windows(dataset.trials(MODEL_COLUMNS))["features"], seen["features"])


def test_identify_metrics_per_world_bucket():
    mass = array_field("mass_scales", pa.float64(), (17,))
    robots = pa.table(
        {
            "robot_index": [0, 1, 2, 3],
            "ground_friction": [0.7, 1.0, 1.3, 1.4],
            "foot_friction": [1.0] * 4,
            "motor_force": [1.0] * 4,
            "motor_speed": [1.0] * 4,
        }
    ).append_column(mass, pa.FixedSizeListArray.from_arrays(pa.array(np.ones(4 * 17)), type=mass.type))
    results = pa.table({"robot_index": [3, 0, 2], "correct": [True, False, True], "certified": [True, True, False]})
    buckets = world_metrics(robots, results)
    assert list(buckets) == ["ground_friction"]  # the fixed factors have no buckets
    assert buckets["ground_friction"]["low"] == {
        "robots": 1,
        "factor_range": [0.7, 0.7],
        "exact": 0.0,
        "certified_rate": 1.0,
        "wrong_certified": 1,
    }
    assert buckets["ground_friction"]["high"]["robots"] == 2 and "nominal" not in buckets["ground_friction"]
    assert world_metrics(robots.drop_columns(list(WORLD_COLUMNS)), results) == {}


@pytest.mark.parametrize(
    "world, field",
    [
        ({"ground_friction": {"low": 1.5, "high": 0.6}}, "world.ground_friction"),
        ({"motor_force": {"low": math.nan, "high": 1.0}}, "world.motor_force.low"),
        ({"motor_speed": {"low": 0.0, "high": 1.0}}, "world.motor_speed.low"),
        ({"mass_scale": {"low": 1.0, "high": 11.0}}, "world.mass_scale.high"),
        ({"gravity": {"low": 1.0, "high": 1.0}}, "world.gravity"),
    ],
)
def test_bad_world_ranges_are_refused_naming_the_field(world, field):
    with pytest.raises(ValidationError) as error:
        GenerateSpec(robots=2, world=world)
    assert field in {".".join(map(str, e["loc"])) for e in error.value.errors()}


@pytest.mark.parametrize(
    "flags, named",
    [
        (["--friction", "1.5:0.6"], "world.ground_friction"),
        (["--motor-force", "nan"], "world.motor_force.low"),
        (["--motor-speed", "0"], "world.motor_speed.low"),
        (["--mass-scale", "heavy"], "--mass-scale"),
    ],
)
def test_cli_refuses_bad_world_flags_with_one_line(tmp_path, capsys, flags, named):
    assert main(["generate", "--robots", "2", "--out", str(tmp_path / "x"), *flags]) == 2
    err = capsys.readouterr().err
    assert named in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_cli_reads_a_world_file_and_flags_override_it(tmp_path, capsys):
    (tmp_path / "w.json").write_text('{"ground_friction": {"low": 3.0, "high": 1.0}}')
    assert main(["generate", "--robots", "2", "--out", str(tmp_path / "x"), "--world", str(tmp_path / "w.json")]) == 2
    assert "world.ground_friction" in capsys.readouterr().err
    (tmp_path / "w.json").write_text("[1, 2]")
    assert main(["generate", "--robots", "2", "--out", str(tmp_path / "x"), "--world", str(tmp_path / "w.json")]) == 2
    assert "--world" in capsys.readouterr().err
