"""identify on robots generated here: exact and certified without a model, a changed joint
refused, noise and an unknown ground handled, the endpoint and the CLI guarded."""

import json
import math
from types import SimpleNamespace

import httpx
import numpy as np
import pytest
from morphid.schemas.babbling import BabblingSettings
from morphid.schemas.constants import RIGHT_FACES
from morphid.schemas.identify import IdentifySettings
from morphid.schemas.morphology import LegCode, RobotCode
from morphid.schemas.noise import NoiseModel, add_noise
from morphid.services.cli import main
from morphid.services.recordings import recording_json
from morphid.workers.babbling import babble_robot
from morphid.workers.gait import rest_from_targets
from morphid.workers.identify import Trial, identify
from morphid.workers.identify.height_noise import height_noise_m
from morphid.workers.identify.likelihood import STANCE_WEIGHT, SWING_RANGE_M, height_nll
from morphid.workers.identify.replay import certify_threshold, replay_error
from morphid.workers.sampling import take_accepted
from morphid.workers.shard_writer import write_shard
from scipy import special

from tests.server import Server

TOKEN = "identify-token"
SEED = 23
ROBOTS = 3


@pytest.fixture(scope="module")
def robots(session):
    """(code, [trial], babbled) of a few robots that stand, babbled one trial of 2 gait
    cycles each; babbled holds the rest posture and the TrialRecords as a shard stores them."""
    accepted, _ = take_accepted(session, ROBOTS, SEED)
    settings = BabblingSettings(trials=1, steps=2)
    out = []
    for draw, result in accepted:
        recording = babble_robot(
            session.load(result.code), result.posture, settings, SEED, (0, draw), code=result.code, robot_index=draw
        )
        assert not recording.dropped
        trials = [Trial(t.targets, t.base_position, t.base_orientation, t.joint_positions) for t in recording.trials]
        out.append((result.code, trials, SimpleNamespace(posture=result.posture, records=recording.trials)))
    return out


def _arrays(trials):
    return {
        name: np.stack([getattr(t, name) for t in trials])
        for name in ("targets", "base_position", "base_orientation", "joint_positions")
    }


def test_true_code_is_identified_and_certified(session, robots):
    for code, trials, _ in robots:
        result = identify(session, trials)
        assert str(result.code) == str(code)
        assert result.certified and result.stopped == "certified" and result.evidence == ("geometry",)
        assert result.consistency.consistent and result.replay_error is None  # no replay: the world may differ
        assert abs(result.time_offset_s) < 0.01  # estimated: the simulator's streams are in step
        assert [str(c.leg) for c in result.legs[0][:1]] == [str(code.legs[0])]
        assert len(result.legs[0]) == len(result.legs[1]) == 5


def test_in_the_simulators_world_a_replay_certifies_too(session, robots):
    settings = IdentifySettings(dynamics="simulator", time_offset_s=0.0)
    for code, trials, _ in robots:
        result = identify(session, trials, settings)
        assert str(result.code) == str(code) and result.time_offset_s == 0.0
        assert result.evidence == ("geometry", "replay") and result.replay_error <= result.threshold


def test_the_rest_posture_comes_back_from_the_targets(robots):
    for _, trials, babbled in robots:
        rest = rest_from_targets(trials[0].targets)
        assert np.allclose(rest, babbled.posture.normalised, atol=1e-6)


def test_a_changed_joint_does_not_replay_and_is_not_the_answer(session, robots):
    code, trials, _ = robots[0]
    leg1 = code.legs[0]
    changed = RobotCode.from_right_legs(LegCode(leg1.face, leg1.c1, (leg1.c2 + 1) % 12, leg1.c3), code.legs[1])
    noise = NoiseModel()
    assert replay_error(session, changed, trials[0], 8, noise) > 10 * certify_threshold(noise)
    assert replay_error(session, code, trials[0], 8, noise) < certify_threshold(noise)


def _observed(trials, noise, rng, lift_m=0.0):
    out = []
    for t in trials:
        position, orientation, joints = add_noise(t.base_position, t.base_orientation, t.joint_positions, noise, rng)
        out.append(Trial(t.targets, position + np.array([0.0, 0.0, lift_m]), orientation, joints))
    return out


def test_camera_and_encoder_noise(session, robots):
    noise = NoiseModel.camera_and_encoders()
    rng = np.random.default_rng(0)
    for code, trials, _ in robots:
        result = identify(session, _observed(trials, noise, rng), IdentifySettings(noise=noise))
        assert str(result.code) == str(code)


def test_an_unknown_ground_is_fitted(session, robots):
    for code, trials, _ in robots:
        result = identify(
            session, _observed(trials, NoiseModel(), None, lift_m=0.37), IdentifySettings(ground_height_m=None)
        )
        assert str(result.code) == str(code)
        assert abs(result.legs[0][0].ground_m - 0.37) < 0.005


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("identify-home"), MORPHID_API_TOKEN=TOKEN).start()
    yield s
    s.stop()


def _post(server, body, token=TOKEN, content=None):
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    if content is not None:
        return httpx.post(
            f"{server.url}/v1/identify",
            content=content,
            headers={**headers, "Content-Type": "application/json"},
            timeout=120,
        )
    return httpx.post(f"{server.url}/v1/identify", json=body, headers=headers, timeout=120)


def test_endpoint_identifies_a_single_trial_body(server, robots):
    code, trials, _ = robots[1]
    answer = _post(server, recording_json(_arrays(trials[:1])))
    assert answer.status_code == 200, answer.text
    body = answer.json()
    assert body["code"] == str(code) and body["certified"] and body["trials"] == 1
    assert len(body["legs"]) == 2 and len(body["legs"][0]) == 5 and body["seconds"] > 0


def test_endpoint_needs_the_token(server, robots):
    body = recording_json(_arrays(robots[0][1]))
    assert _post(server, body, token=None).status_code == 401
    assert _post(server, body, token="wrong").status_code == 401


@pytest.mark.parametrize(
    "mutate, fragment",
    [
        (lambda b: b["trials"][0]["base_position"].pop(), "base_position must have shape"),
        (lambda b: b["trials"][0]["joint_positions"][3].append(0.0), "ragged"),
        (lambda b: b["trials"][0]["targets"].__setitem__(0, [1e39] * 12), "NaN or inf"),
        (lambda b: b["trials"][0]["base_orientation"].__setitem__(0, [0.0] * 4), "zero-length quaternion"),
        (lambda b: b.update(noise={"position_std_m": -1}), "noise"),
        (lambda b: b.update(features=[[[0.0] * 30]]), "exactly one of trials or features"),
        (lambda b: b.update(model="no-such-model"), "no-such-model"),
    ],
)
def test_malformed_requests_get_4xx_naming_the_problem(server, robots, mutate, fragment):
    body = recording_json(_arrays(robots[0][1]))
    mutate(body)
    answer = _post(server, body)
    assert 400 <= answer.status_code < 500, answer.text
    assert fragment in answer.text


def test_nan_in_the_body_is_a_422(server, robots):
    body = recording_json(_arrays(robots[0][1]))
    body["trials"][0]["targets"][0][0] = math.nan
    answer = _post(server, None, content=json.dumps(body))
    assert answer.status_code == 422, answer.text


def test_cli_reads_parquet_rows_and_json_and_refuses_bad_input(robots, tmp_path, capsys):
    code, trials, babbled = robots[2]
    arrays = _arrays(trials)
    rows = write_shard(babbled.records, tmp_path, "shard-00000.parquet")  # a shard, as a dataset stores it
    assert main(["identify", str(tmp_path / "data" / rows.name)]) == 0
    line = json.loads(capsys.readouterr().out.strip())
    assert line["code"] == line["true_code"] == str(code) and line["certified"]

    (tmp_path / "one.json").write_text(json.dumps(recording_json(arrays)))
    assert main(["identify", str(tmp_path / "one.json"), "--ground", "unknown"]) == 0
    assert json.loads(capsys.readouterr().out.strip())["code"] == str(code)

    (tmp_path / "bad.json").write_text('{"trials": [{"targets": [[0.0]]}]}')
    assert main(["identify", str(tmp_path / "bad.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "joint_positions" in err[0]  # base_position may be left out (an IMU, no camera)


def test_a_mirrored_recording_is_the_same_robot(robots):
    """The family's symmetry that the classifier's mirror augmentation relies on, checked
    against the geometry: the mirrored trial's best leg candidates are the robot's own."""
    from morphid.schemas.model_inputs import mirror_trial
    from morphid.workers.identify.grid_scores import leg_scores

    for code, trials, _ in robots:
        mirrored = [
            Trial(*mirror_trial(t.targets, t.base_position, t.base_orientation, t.joint_positions)) for t in trials
        ]
        scores = leg_scores(mirrored, height_noise_m(NoiseModel()), 0.0)
        for leg, s in zip(code.legs[:2], scores):
            f, c1, c2, c3 = np.unravel_index(int(s.nll.argmin()), s.nll.shape)
            assert (RIGHT_FACES[f], c1, c2, c3) == (leg.face, leg.c1, leg.c2, leg.c3)


def test_a_robot_with_one_joint_turned_is_found_as_the_new_robot(session, robots):
    """The paper's motivation: a module turned by 30 degrees. The recording of the changed
    robot identifies as the changed code, not the one it was built from."""
    from morphid.workers.posture import find_rest_posture

    code, _, _ = robots[0]
    for head in range(6):
        legs = [code.legs[0], code.legs[1]]
        leg = legs[head // 3]
        joints = list(leg.joints)
        joints[head % 3] = (joints[head % 3] + 1) % 12
        legs[head // 3] = LegCode(leg.face, *joints)
        changed = RobotCode.from_right_legs(*legs)
        verdict = find_rest_posture(session, changed, np.random.default_rng(head))
        if verdict.accepted:
            break
    else:
        pytest.skip("none of the six one-joint changes of this robot stands")
    settings = BabblingSettings(trials=1, steps=2)
    recording = babble_robot(
        session.load(changed), verdict.posture, settings, SEED, (9, head), code=changed, robot_index=0
    )
    assert not recording.dropped
    trials = [Trial(t.targets, t.base_position, t.base_orientation, t.joint_positions) for t in recording.trials]
    result = identify(session, trials)
    assert str(result.code) == str(changed) != str(code) and result.certified


def _post_bytes(server, content, media_type, params=None):
    headers = {"Authorization": f"Bearer {TOKEN}", "Content-Type": media_type}
    return httpx.post(f"{server.url}/v1/identify", content=content, params=params, headers=headers, timeout=120)


def test_arrow_and_parquet_bodies_identify_and_a_bad_one_is_a_4xx(server, robots, tmp_path):
    from morphid.schemas.recording_arrow import ARROW_STREAM, trials_to_arrow

    code, trials, babbled = robots[2]
    answer = _post_bytes(server, trials_to_arrow(_arrays(trials)), ARROW_STREAM)
    assert answer.status_code == 200, answer.text
    assert answer.json()["code"] == str(code)
    shard = write_shard(babbled.records, tmp_path, "shard-00000.parquet")  # format 3: targets coded
    answer = _post_bytes(server, (tmp_path / "data" / shard.name).read_bytes(), "application/vnd.apache.parquet")
    assert answer.status_code == 200, answer.text
    assert answer.json()["code"] == str(code)
    both = write_shard([*robots[0][2].records, *babbled.records], tmp_path, "shard-00001.parquet")
    refused = _post_bytes(server, (tmp_path / "data" / both.name).read_bytes(), "application/vnd.apache.parquet")
    assert refused.status_code == 422 and "2 robots" in refused.text
    assert _post_bytes(server, b"not parquet", "application/vnd.apache.parquet").status_code == 422
    assert _post_bytes(server, b"{}", "text/csv").status_code == 415
    json_with_query = _post_bytes(
        server, json.dumps(recording_json(_arrays(trials))), "application/json", {"model": "m"}
    )
    assert json_with_query.status_code == 422 and "query" in json_with_query.text


def test_a_burst_past_the_identify_queue_gets_503_with_retry_after_and_no_request_is_lost(server, robots):
    """The server's bound is its Ray's 2 CPUs running and 8 waiting: 16 at once overflow it."""
    import concurrent.futures

    body = recording_json(_arrays(robots[0][1]))
    with concurrent.futures.ThreadPoolExecutor(16) as pool:
        answers = list(pool.map(lambda _: _post(server, body), range(16)))
    statuses = sorted(a.status_code for a in answers)
    assert set(statuses) == {200, 503} and statuses.count(200) >= 10, statuses
    assert all(a.headers["retry-after"].isdigit() for a in answers if a.status_code == 503)
    assert httpx.get(f"{server.url}/v1/server").json()["identify_running"] == 2


@pytest.mark.parametrize("sigma", [0.002, 0.0045, 0.0135])
def test_the_tabulated_mixture_matches_its_formula(sigma):
    """height_nll reads the stance/swing mixture from a table: it must agree with the
    formula (in float64) everywhere, deep under the ground and far above it included."""
    heights = np.linspace(-80 * sigma, 80 * sigma, 20001)
    log_stance = math.log(STANCE_WEIGHT / (sigma * math.sqrt(2 * math.pi))) - 0.5 * (heights / sigma) ** 2
    log_swing = math.log((1 - STANCE_WEIGHT) / SWING_RANGE_M) + special.log_ndtr(heights / sigma)
    exact = -np.logaddexp(log_stance, log_swing)
    tabled = height_nll(heights.astype(np.float32)[None, :], 0.0, sigma)  # one frame, a candidate per height
    np.testing.assert_allclose(tabled, exact, rtol=1e-5, atol=1e-3)
