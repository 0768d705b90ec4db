"""A real robot's own logs in: timed streams, ROS 2 bags (MCAP, sqlite3), ROS 1 bags, CSV.

The logs are made from a trial of morphid's simulator recorded at every physics step in a
changed world (tests.robot_logs: joint states at 100 Hz under shuffled names with two
signs flipped, the pose at 200 Hz with jitter, 30 ms late, frames dropped, the camera 5 cm
off the body centre with its origin where it started, an IMU at 200 Hz), written with
rosbags as real bags.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import httpx
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import yaml
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.recording_arrow import ARROW_STREAM, timed_table, timed_trials_to_arrow, trials_to_arrow
from morphid.schemas.streams import MAX_BRIDGED_GAP_S, Stream, StreamError, on_substep_clock
from morphid.schemas.world import SUBSTEP_S, Dynamics
from morphid.services.cli import main
from morphid.workers.physics_rate import babble_at_physics_rate
from morphid.workers.sampling import take_accepted

from tests.robot_logs import Loggers, gaining, make_logs, stream_map, write_csv, write_ros1, write_ros2
from tests.server import Server

SEED = 7
CHANGED = Dynamics(ground_friction=0.8, motor_force=0.85, motor_speed=0.9)
CAMERA = ["--position-noise-m", "0.002", "--orientation-noise-deg", "0.5", "--joint-noise-deg", "0.1"]
CAMERA_WORLD = [*CAMERA, "--ground", "unknown"]  # the camera's origin is where it started: the ground's height unknown
IMU = ["--orientation-noise-deg", "0.5", "--joint-noise-deg", "0.1"]
TOKEN = "logs-token"


@pytest.fixture(scope="module")
def trace(session):
    """A robot, and its trial at every physics step in a changed world."""
    (_, robot), *_ = take_accepted(session, 1, SEED)[0]
    recorded = babble_at_physics_rate(
        session, robot.code, robot.posture, BabblingSettings(trials=1, steps=6), SEED, (0, 0), CHANGED
    )
    assert recorded is not None
    return str(robot.code), recorded


@pytest.fixture(scope="module")
def logs(trace):
    return make_logs(trace[1], Loggers(), np.random.default_rng(SEED))


@pytest.fixture(scope="module")
def folder(tmp_path_factory, logs):
    """The logs as a ROS 2 MCAP bag, a ROS 2 sqlite3 bag, a ROS 1 bag and CSV files, with
    their stream maps."""
    root = tmp_path_factory.mktemp("logs")
    write_ros2(logs, root / "mcap")
    write_ros2(logs, root / "sqlite3", "sqlite3")
    write_ros1(logs, root / "run.bag")
    write_csv(logs, root / "csv")
    for name, streams in (
        ("map.yaml", stream_map(logs)),
        ("csv.yaml", stream_map(logs, bag=False)),
        ("imu.yaml", stream_map(logs, pose=False)),
    ):
        (root / name).write_text(yaml.safe_dump(streams))
    return root


def _answer(capsys, *argv: str) -> dict:
    assert main(["identify", *argv]) == 0
    return json.loads(capsys.readouterr().out.strip())


@pytest.mark.parametrize(("log", "streams"), [("mcap", "map"), ("sqlite3", "map"), ("run.bag", "map"), ("csv", "csv")])
def test_a_robots_own_logs_give_its_code_certified(trace, folder, capsys, log, streams):
    """The camera's pose on its own clock, 30 ms late, from a camera 5 cm off the centre
    whose origin is where it started (so the ground's height is unknown)."""
    answer = _answer(
        capsys, str(folder / log), "--streams", str(folder / f"{streams}.yaml"), *CAMERA, "--ground", "unknown"
    )
    assert answer["code"] == trace[0] and answer["certified"] and answer["evidence"] == ["geometry"]
    assert abs(answer["time_offset_s"] - Loggers().pose_delay_s) < 0.015
    rates = {s["name"]: s["rate_hz"] for s in answer["streams"][0]}
    assert rates["joint_positions"] == pytest.approx(100.0, rel=1e-3)
    assert rates["base_position"] == pytest.approx(200.0, rel=1e-2)


def test_a_camera_clock_of_its_own_rate_is_estimated_and_past_the_bound_refused(trace, logs, capsys, tmp_path):
    """A camera clock 0.5% fast puts its pose 30 ms late at the start and ~90 ms at the
    end; no single offset pairs both, and before the rate was fitted the answer was
    wrong and refused. 2% is past the default bound of 1%: refused, never certified."""
    for rate, certified in ((0.005, True), (0.02, False)):
        stretched = gaining(logs, rate)
        write_ros2(stretched, tmp_path / f"bag{rate}")
        (tmp_path / "map.yaml").write_text(yaml.safe_dump(stream_map(stretched)))
        answer = _answer(capsys, str(tmp_path / f"bag{rate}"), "--streams", str(tmp_path / "map.yaml"), *CAMERA_WORLD)
        assert answer["certified"] is certified, answer
        if certified:
            assert answer["code"] == trace[0]
            assert abs(answer["clock_rate"] - rate) < 0.002
        else:
            assert answer["stopped"] == "inconsistent"


def test_a_camera_mount_declared_wrong_is_refused_and_where_it_is_reported(trace, logs, folder, capsys, tmp_path):
    """The map puts the camera at the body centre; it sits 5 cm along x. A wrong code can
    bend to a lever arm the true one cannot, so the answer is refused, and the fitted
    mount says what to write in the map."""
    wrong = stream_map(logs)
    wrong["pose"]["mount"] = {"translation_m": [0.0, 0.0, 0.0]}
    (tmp_path / "wrong.yaml").write_text(yaml.safe_dump(wrong))
    answer = _answer(capsys, str(folder / "mcap"), "--streams", str(tmp_path / "wrong.yaml"), *CAMERA_WORLD)
    assert not answer["certified"] and answer["stopped"] == "inconsistent" and answer["mount_nats"] > 15
    error = np.array(answer["camera_mount_error_m"])
    assert np.abs(error - [0.05, 0.0]).max() < 0.02, error
    right = _answer(capsys, str(folder / "mcap"), "--streams", str(folder / "map.yaml"), *CAMERA_WORLD)
    assert right["certified"] and right["mount_nats"] < 15 and np.abs(right["camera_mount_error_m"]).max() < 0.01


def test_one_joint_reading_wrong_shows_in_the_encoder_statistic(trace, logs, folder, capsys, tmp_path):
    """One encoder 10 deg off, none declared: a wrong code can absorb it (bench/identify.py
    --audit certified three such). Freeing every encoder's offset explains it, which the
    answer reports as encoder_nats; as declared, the recording gains little from it."""
    as_declared = _answer(capsys, str(folder / "mcap"), "--streams", str(folder / "map.yaml"), *CAMERA_WORLD)
    joints = logs.joints.copy()
    joints[:, 0] += math.radians(10.0)
    write_ros2(replace(logs, joints=joints), tmp_path / "off")
    off = _answer(capsys, str(tmp_path / "off"), "--streams", str(folder / "map.yaml"), *CAMERA_WORLD)
    assert off["encoder_nats"] > as_declared["encoder_nats"] + 20.0, (off["encoder_nats"], as_declared["encoder_nats"])


def test_a_camera_world_tilted_against_gravity_is_levelled_by_the_imu_or_by_the_tilt_it_measures(
    trace, capsys, tmp_path
):
    """A tracking camera whose world is turned 4 deg against gravity puts the ground on a
    slope. With the IMU's gravity (`gravity: imu`) the world is levelled as read and the
    answer certified as declared; on its own the tilt test refuses it as declared and
    measures the tilt, and the recording levelled by it (redeclared) certifies, saying so."""
    tilted = make_logs(trace[1], Loggers(camera_world_tilt_rad=math.radians(4.0)), np.random.default_rng(SEED))
    write_ros2(tilted, tmp_path / "bag")
    answers = {}
    for gravity in ("pose", "imu"):
        (tmp_path / "map.yaml").write_text(yaml.safe_dump(stream_map(tilted, gravity=gravity)))
        answers[gravity] = _answer(
            capsys, str(tmp_path / "bag"), "--streams", str(tmp_path / "map.yaml"), *CAMERA_WORLD
        )
        assert answers[gravity]["certified"] and answers[gravity]["code"] == trace[0], (gravity, answers[gravity])
    assert "redeclared_tilt_rad" not in answers["imu"] and answers["imu"]["tilt_nats"] < 15  # None is left out
    measured = math.degrees(math.hypot(*answers["pose"]["redeclared_tilt_rad"]))
    assert abs(measured - 4.0) < 1.0, answers["pose"]["redeclared_tilt_rad"]


def test_an_imu_alone_with_the_pose_left_out_of_the_map(trace, folder, capsys):
    answer = _answer(capsys, str(folder / "mcap"), "--streams", str(folder / "imu.yaml"), *IMU)
    assert answer["code"] == trace[0] and answer["certified"] and answer["evidence"] == ["proprioception"]
    assert abs(answer["time_offset_s"]) < 0.01  # the IMU in step with the encoders


def test_an_imu_late_against_the_encoders_has_its_offset_estimated(trace, logs, capsys, tmp_path):
    late = replace(logs, imu_times=logs.imu_times + 0.04)  # each orientation stamped 40 ms after it was
    write_ros2(late, tmp_path / "late")
    (tmp_path / "imu.yaml").write_text(yaml.safe_dump(stream_map(late, pose=False)))
    answer = _answer(capsys, str(tmp_path / "late"), "--streams", str(tmp_path / "imu.yaml"), *IMU)
    assert answer["code"] == trace[0] and answer["certified"]
    assert abs(answer["time_offset_s"] - 0.04) < 0.01


def test_the_imported_recording_identified_again_gives_the_same_answer(folder, capsys, tmp_path):
    """`morphid import` writes today's recording, which predict and verify read too."""
    from_log = _answer(
        capsys, str(folder / "mcap"), "--streams", str(folder / "map.yaml"), *CAMERA, "--ground", "unknown"
    )
    assert (
        main(["import", str(folder / "mcap"), "--streams", str(folder / "map.yaml"), "-o", str(tmp_path / "r.json")])
        == 0
    )
    assert "joint_positions: 1251 samples at 100.0 Hz" in capsys.readouterr().err
    again = _answer(capsys, str(tmp_path / "r.json"), *CAMERA, "--ground", "unknown")
    assert (again["code"], again["certified"], again["stopped"]) == (from_log["code"], True, "certified")
    # on the sub-step clock the camera's offset pairs joints interpolated between rows 0.125 s apart, not
    # the 100 Hz log's: the same answer, by a smaller margin
    assert again["margin_nats"] <= from_log["margin_nats"] + 1.0
    assert (
        main(["import", str(folder / "mcap"), "--streams", str(folder / "map.yaml"), "-o", str(tmp_path / "r.parquet")])
        == 0
    )
    parquet = _answer(capsys, str(tmp_path / "r.parquet"), *CAMERA, "--ground", "unknown")
    assert parquet["code"] == from_log["code"] and parquet["certified"]


def _refused(capsys, tmp_path, log, streams: dict, *more: str) -> str:
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(streams))
    out = tmp_path / "never.json"
    assert main(["import", str(log), "--streams", str(tmp_path / "bad.yaml"), "-o", str(out), *more]) == 2
    assert not out.exists()  # nothing half-written
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    return err[0]


def test_logs_that_do_not_read_as_their_map_says_are_refused_naming_what(logs, folder, capsys, tmp_path):
    base = stream_map(logs)
    absent = base | {"joints": base["joints"] | {"topic": "/joints"}}
    assert "no topic /joints" in _refused(capsys, tmp_path, folder / "mcap", absent)
    wrong = base | {"pose": base["pose"] | {"type": "geometry_msgs/PoseWithCovarianceStamped"}}
    message = _refused(capsys, tmp_path, folder / "run.bag", wrong)
    assert "/camera/pose" in message and "PoseStamped" in message
    names = dict(base["joints"]["names"])
    ghost = next(iter(names))
    names["ghost_motor"] = names.pop(ghost)
    message = _refused(capsys, tmp_path, folder / "mcap", base | {"joints": base["joints"] | {"names": names}})
    assert "ghost_motor" in message
    twice = dict(base["joints"]["names"])
    first, second = list(twice)[:2]
    twice[second] = twice[second] | {"joint": twice[first]["joint"]}
    message = _refused(capsys, tmp_path, folder / "mcap", base | {"joints": base["joints"] | {"names": twice}})
    assert "named more than once" in message and twice[first]["joint"] in message


def test_a_long_gap_or_a_clock_running_backwards_is_refused_naming_stream_and_time(trace, logs, capsys, tmp_path):
    gap = make_logs(trace[1], Loggers(joint_gap=(3.0, 2.0)), np.random.default_rng(SEED))
    write_ros2(gap, tmp_path / "gap")
    message = _refused(capsys, tmp_path, tmp_path / "gap", stream_map(gap))
    assert "joint_positions" in message and "no sample for 2.0" in message and "from 3.4" in message
    write_csv(logs, tmp_path / "csv")
    lines = (tmp_path / "csv" / "pose.csv").read_text().splitlines()
    lines[100], lines[101] = lines[101], lines[100]
    (tmp_path / "csv" / "pose.csv").write_text("\n".join(lines) + "\n")
    message = _refused(capsys, tmp_path, tmp_path / "csv", stream_map(logs, bag=False))
    assert "base_position" in message and "time runs backwards" in message


def test_streams_on_the_substep_clock_interpolate_hold_and_bridge():
    times = np.arange(0.0, 3.0, 0.01)
    angles = np.column_stack([np.sin(times), times])
    commands = np.floor(times / SUBSTEP_S)[:, None]  # a plan held per sub-step, switching at 100 Hz
    with_gap = np.concatenate([times[:100], times[100 + int(MAX_BRIDGED_GAP_S / 0.01) - 1 :]])
    streams = {
        "joint_positions": Stream(times, angles),
        "targets": Stream(times, commands),
        "base_position": Stream(with_gap, np.column_stack([with_gap] * 3)),
    }
    resampled = on_substep_clock(streams, 0.5)
    clock = 0.5 + SUBSTEP_S * np.arange(resampled.substeps + 1)
    assert np.allclose(resampled.arrays["joint_positions"][:, 1], clock)
    assert np.allclose(resampled.arrays["base_position"][:, 0], clock)  # across the bridged gap
    assert np.array_equal(resampled.arrays["targets"][:, 0], np.arange(4, 4 + resampled.substeps))
    report = {r.name: r for r in resampled.reports}["base_position"]
    assert report.gaps_bridged == 1 and report.longest_gap_s <= MAX_BRIDGED_GAP_S
    too_long = np.concatenate([times[:100], times[130:]])
    with pytest.raises(StreamError, match=r"base_position: no sample for 0\.3"):
        on_substep_clock(streams | {"base_position": Stream(too_long, np.column_stack([too_long] * 3))})
    dropped = angles.copy()
    dropped[50:55] = np.nan  # dropped samples, bridged
    assert on_substep_clock({"joint_positions": Stream(times, dropped)}).reports[0].gaps_bridged == 1
    stops = times[times < 2.0]  # the camera stops a second before the encoders: the span ends with it, and says so
    ended = on_substep_clock(streams | {"base_position": Stream(stops, np.column_stack([stops] * 3))})
    report = {r.name: r for r in ended.reports}
    assert report["base_position"].last_s == pytest.approx(1.99) and report["joint_positions"].last_s > 2.9
    assert all(r.used_to_s == pytest.approx(SUBSTEP_S * ended.substeps) for r in ended.reports)
    assert ended.substeps == math.floor(1.99 / SUBSTEP_S)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("logs-home"), MORPHID_API_TOKEN=TOKEN).start()
    yield s
    s.stop()


def _post(server, content: bytes, media_type: str, params: dict | None = None) -> httpx.Response:
    headers = {"Authorization": f"Bearer {TOKEN}", "Content-Type": media_type}
    return httpx.post(f"{server.url}/v1/identify", content=content, headers=headers, params=params, timeout=120)


def test_the_endpoint_takes_a_timed_recording_and_refuses_a_long_gap(server, trace, logs, folder):
    from morphid.services.cli.logs import log_request

    body = log_request(folder / "mcap", folder / "map.yaml")
    settings = {
        "noise": {"position_std_m": 0.002, "orientation_std_rad": math.radians(0.5), "joint_std_rad": math.radians(0.1)}
    }
    answer = _post(server, json.dumps(body | settings | {"ground_height_m": None}).encode(), "application/json")
    assert answer.status_code == 200, answer.text
    assert answer.json()["code"] == trace[0] and answer.json()["certified"]
    assert {s["name"] for s in answer.json()["streams"][0]} == {
        "joint_positions",
        "targets",
        "base_position",
        "base_orientation",
    }
    query = {"settings": json.dumps(settings | {"ground_height_m": None})}
    arrow = _post(server, timed_trials_to_arrow(body["trials"]), ARROW_STREAM, query | {"clearance": "true"})
    assert arrow.status_code == 200, arrow.text
    assert arrow.json()["code"] == trace[0] and arrow.json()["certified"] and arrow.json()["streams"]
    clearance = arrow.json()["clearance"]  # the evidence's curves, as the web page draws them
    assert [c["name"] for c in clearance["codes"]] == ["answer", "runner-up"]
    heights = np.array(clearance["codes"][0]["heights_mm"])
    assert heights.shape[1] == 4 and (np.sort(heights, axis=1)[:, 1] < 3 * clearance["noise_mm"]).mean() > 0.95
    sink = pa.BufferOutputStream()
    pq.write_table(timed_table(body["trials"]), sink)
    parquet = _post(server, sink.getvalue().to_pybytes(), "application/vnd.apache.parquet", query)
    assert parquet.status_code == 200 and parquet.json()["code"] == trace[0], parquet.text
    trial = body["trials"][0]
    ragged = timed_table([trial | {"base_position": [row[:2] for row in trial["base_position"]]}])
    short = _post(server, timed_trials_to_arrow(ragged.to_pylist()), ARROW_STREAM, query)
    assert short.status_code == 422 and "base_position" in short.text, short.text
    keep = [i for i, t in enumerate(trial["joint_positions_times_s"]) if not 3.0 <= t < 5.0]
    trial["joint_positions"] = [trial["joint_positions"][i] for i in keep]
    trial["joint_positions_times_s"] = [trial["joint_positions_times_s"][i] for i in keep]
    answer = _post(server, json.dumps(body).encode(), "application/json")
    assert answer.status_code == 422 and "joint_positions: no sample for 2.0" in answer.text


def test_an_arrow_body_takes_every_setting_in_its_query(server, trace):
    """The bug: an Arrow or Parquet body took only model and version, so a real recording
    sent so was identified as if it were exact. Declared 4x camera noise must reach the
    identifier (it then certifies nothing: noise_too_high)."""
    _, recorded = trace
    rows = recorded.substep_rows
    arrays = {
        "targets": recorded.targets[None].astype(np.float32),
        "base_position": rows[2][None],
        "base_orientation": rows[3][None],
        "joint_positions": rows[4][None],
    }
    exact = _post(server, trials_to_arrow(arrays), ARROW_STREAM)
    assert exact.status_code == 200 and exact.json()["certified"], exact.text
    heavy = {
        "noise": {"position_std_m": 0.008, "orientation_std_rad": math.radians(2.0), "joint_std_rad": math.radians(0.4)}
    }
    noisy = _post(server, trials_to_arrow(arrays), ARROW_STREAM, {"settings": json.dumps(heavy)})
    assert noisy.status_code == 200 and noisy.json()["stopped"] == "noise_too_high", noisy.text
    bad = _post(
        server, trials_to_arrow(arrays), ARROW_STREAM, {"settings": json.dumps({"noise": {"position_std_m": -1}})}
    )
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "settings", "noise", "position_std_m"]


def test_the_evidence_is_drawn_for_the_answer_and_its_runner_up(trace, folder, capsys, tmp_path):
    from morphid.schemas.morphology import RobotCode

    picture = tmp_path / "evidence.png"
    answer = _answer(capsys, str(folder / "mcap"), "--streams", str(folder / "imu.yaml"), *IMU, "--plot", str(picture))
    assert answer["plot"] == str(picture) and picture.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert picture.stat().st_size > 20_000  # two panels of four legs' curves, not an empty figure
    legs = answer["legs"]
    nearest = RobotCode.parse(trace[0]).legs[:2]
    assert [(c["face"], c["c1"], c["c2"], c["c3"]) for c in (legs[0][0], legs[1][0])] == [
        (leg.face, *leg.joints) for leg in nearest
    ]
