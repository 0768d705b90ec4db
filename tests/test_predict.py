"""The predict endpoint end to end: a tiny model trained here, registered, served by a real
uvicorn server, asked about raw recordings."""

import concurrent.futures
import json
import math

import httpx
import numpy as np
import pytest
from morphid.schemas.generation import GenerateSpec
from morphid.schemas.rotations import euler_from_quaternion
from morphid.services.cli import main
from morphid.services.recordings import recording_json, robot_trials
from morphid.trainer.config import TrainConfig
from morphid.trainer.dataset import Dataset
from morphid.trainer.predict import Predictor
from morphid.trainer.training import run_training
from morphid.workers.generate import run_generation

from tests.server import Server

SPEC = GenerateSpec(robots=8, seed=11, shard_size=4, babbling={"trials": 4, "steps": 2})


@pytest.fixture(scope="module")
def served(ray_local, tmp_path_factory):
    home = tmp_path_factory.mktemp("predict-home")
    run_generation(SPEC, str(home / "datasets" / "tiny"), "tiny")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("RAY_TRAIN_HEALTH_CHECK_INTERVAL_S", "0.1")
        model = run_training(
            TrainConfig(
                dataset=str(home / "datasets" / "tiny"),
                registry=str(home / "models"),
                name="tiny-om",
                epochs=40,
                width=32,
                batch_size=8,
                learning_rate=3e-3,
                patience=None,
                restore_best=False,
            )
        )
    server = Server(home).start()
    yield server, model, Dataset.open(home / "datasets" / "tiny")
    server.stop()


def _post(server, path, body):
    return httpx.post(f"{server.url}{path}", json=body, timeout=60)


def test_raw_recording_predicts_what_the_trainer_predicts_offline(served):
    server, model, dataset = served
    offline = Predictor.load(model.path)
    for code in sorted(model.split().test):
        trials = robot_trials(dataset, code)
        answer = _post(
            server,
            "/v1/models/tiny-om/predict",
            {**recording_json(trials), "top_k": 3, "include_urdf": True, "include_latent": True},
        )
        assert answer.status_code == 200, answer.text
        body = answer.json()
        assert (
            body["code"]
            == offline.predict_trials(
                *(trials[k] for k in ("targets", "base_position", "base_orientation", "joint_positions"))
            ).code
        )
        assert body["windows"] == 4 and body["version"] == model.version
        assert len(body["joints"]) == 6 and len(body["leg"]["top_k"]) == 3
        assert body["leg"]["top_k"][0]["probability"] >= body["leg"]["top_k"][1]["probability"]
        assert 0 < body["confidence"] <= 1 and "<robot" in body["urdf"] and len(body["latent"]) == 32


def test_euler_orientation_and_feature_windows_give_the_same_answer(served):
    server, model, dataset = served
    code = sorted(model.split().test)[0]
    trials = robot_trials(dataset, code)
    quaternion = _post(server, "/v1/models/tiny-om/predict", recording_json(trials)).json()
    euler = recording_json(trials)
    for k, trial in enumerate(euler["trials"]):
        trial["base_euler"] = euler_from_quaternion(trials["base_orientation"][k]).tolist()
        del trial["base_orientation"]
    by_euler = _post(server, "/v1/models/tiny-om/predict", euler).json()
    windows = dataset.arrays()
    features = windows["features"][np.asarray(windows["code"]) == code][..., :30].tolist()  # the spec's 30 features
    by_features = _post(server, "/v1/models/tiny-om/predict", {"features": features}).json()
    assert quaternion["code"] == by_euler["code"] == by_features["code"]
    assert math.isclose(quaternion["confidence"], by_features["confidence"], rel_tol=1e-4)


def _identified_training_robot(model, dataset):
    offline = Predictor.load(model.path)
    for code in sorted(model.split().train):
        trials = robot_trials(dataset, code)
        if (
            offline.predict_trials(
                *(trials[k] for k in ("targets", "base_position", "base_orientation", "joint_positions"))
            ).code
            == code
        ):
            return code, trials
    pytest.fail("the tiny model identifies none of its training robots")


def test_verify_says_same_for_the_true_code_and_flags_a_changed_joint(served):
    server, model, dataset = served
    code, trials = _identified_training_robot(model, dataset)
    same = _post(server, "/v1/models/tiny-om/verify", {**recording_json(trials), "expected_code": code}).json()
    assert same["same"] and same["disagreements"] == [] and same["predicted_code"] == code
    values = [int(v) for v in code.split("_")]
    values[6] = (values[6] + 3) % 12  # leg 2, c2 ...
    values[10] = (12 - values[6]) % 12  # ... and its mirror on leg 3, so the code stays valid
    changed = "_".join(map(str, values))
    flagged = _post(server, "/v1/models/tiny-om/verify", {**recording_json(trials), "expected_code": changed}).json()
    assert not flagged["same"] and [d["head"] for d in flagged["disagreements"]] == ["leg2_c2"]
    assert flagged["probability_same"] < same["probability_same"]


@pytest.mark.parametrize(
    "mutate, fragment",
    [
        (lambda b: b["trials"][0].update(targets=b["trials"][0]["targets"][:-1]), "targets"),
        (lambda b: b["trials"][0]["joint_positions"][3].append(0.0), "ragged"),
        (lambda b: b["trials"][0]["base_position"][2].__setitem__(1, float("nan")), "NaN"),
        (lambda b: b["trials"][0].update(base_euler=[[0, 0, 0]] * 33), "exactly one of base_orientation"),
        (lambda b: b.update(features=[[[0.0] * 30] * 32]), "exactly one of trials or features"),
        (lambda b: b.update(trials=[]), "no trial"),
        (
            lambda b: b.update(
                trials=[{"targets": [[0]], "base_position": [[0]], "base_orientation": [[0]], "joint_positions": [[0]]}]
                * 101
            ),
            "at most 100",
        ),
        (lambda b: b.update(trials=None, features=[[[0.0] * 29] * 32]), "(K, T, 30)"),
        (lambda b: b.update(trials=None, features=[[[0.0] * 30] * 16]), "windows of 32 sub-steps"),
        (lambda b: b.update(colour="red"), "colour"),
        (lambda b: b.update(version=99), "no version 99"),
    ],
)
def test_malformed_inputs_get_4xx_naming_the_problem(served, mutate, fragment):
    server, model, dataset = served
    body = recording_json(robot_trials(dataset, sorted(model.split().test)[0]))
    mutate(body)
    response = httpx.post(
        f"{server.url}/v1/models/tiny-om/predict",
        content=json.dumps(body),
        headers={"Content-Type": "application/json"},
        timeout=60,
    )
    assert 400 <= response.status_code < 500, response.text
    assert fragment in response.text


def test_unknown_model_and_bad_expected_code(served):
    server, model, dataset = served
    body = recording_json(robot_trials(dataset, sorted(model.split().test)[0]))
    assert _post(server, "/v1/models/nope/predict", body).status_code == 404
    assert _post(server, "/v1/models/..%2Fx/predict", body).status_code in (404, 422)
    bad = _post(server, "/v1/models/tiny-om/verify", {**body, "expected_code": "1_2_3"})
    assert bad.status_code == 422 and "16 integers" in bad.text


def test_models_listing_and_input_schema(served):
    server, model, _ = served
    listed = httpx.get(f"{server.url}/v1/models").json()
    assert [m["name"] for m in listed] == ["tiny-om"] and listed[0]["latest"] == model.version
    shown = httpx.get(f"{server.url}/v1/models/tiny-om").json()
    assert shown["input"]["trial"]["base_position"] == [33, 3]
    assert shown["versions"][0]["metrics"]["test_robots"]["count"] == 2


def test_fifty_concurrent_requests_all_succeed(served):
    server, model, dataset = served
    body = recording_json(robot_trials(dataset, sorted(model.split().test)[0]))
    with concurrent.futures.ThreadPoolExecutor(50) as pool:
        statuses = list(pool.map(lambda _: _post(server, "/v1/models/tiny-om/predict", body).status_code, range(50)))
    assert statuses == [200] * 50
    metrics = httpx.get(f"{server.url}/metrics").text
    assert 'morphid_predictions_total{kind="predict",model="tiny-om"}' in metrics


def test_predict_cli_reads_parquet_rows_and_json(served, tmp_path, capsys):
    server, _model, dataset = served
    shard = dataset.shard_paths()[0]
    assert main(["predict", "--model", "tiny-om", "--home", str(server.home), shard]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(lines) == 4 and all(line["code"].count("_") == 15 for line in lines)
    recording = tmp_path / "recording.json"
    recording.write_text(json.dumps(recording_json(robot_trials(dataset, lines[0]["true_code"]))))
    assert main(["predict", "--model", "tiny-om", "--home", str(server.home), str(recording)]) == 0
    assert json.loads(capsys.readouterr().out)["code"] == lines[0]["code"]
    assert main(["predict", "--model", "missing", "--home", str(server.home), str(recording)]) == 2


def test_train_job_through_the_api_registers_a_new_version(served):
    server, model, _ = served
    bad = httpx.post(f"{server.url}/v1/jobs", json={"kind": "train", "dataset_id": "tiny", "training": {"epochs": 0}})
    assert bad.status_code == 422 and "training" in bad.text and "epochs" in bad.text
    missing = httpx.post(f"{server.url}/v1/jobs", json={"kind": "train", "dataset_id": "absent"})
    assert missing.status_code == 422 and "dataset_id" in missing.text
    from morphid.services.client import Client

    client = Client(server.url)
    job = client.submit(
        {
            "kind": "train",
            "dataset_id": "tiny",
            "training": {"name": "tiny-om", "epochs": 2, "width": 16, "batch_size": 8, "patience": None},
        }
    )
    final = client.wait(job["id"], timeout_s=400, poll_s=0.5)
    assert final["state"] == "succeeded", final
    assert final["progress"]["epochs_total"] == 2 and final["progress"]["epochs_done"] == 2
    assert final["result"]["model"] == "tiny-om" and final["result"]["version"] == model.version + 1
    assert httpx.get(f"{server.url}/v1/models/tiny-om").json()["versions"][-1]["version"] == model.version + 1


# --- Arrow bodies ---------------------------------------------------------------------------


def _arrow(trials: dict) -> bytes:
    from morphid.schemas.recording_arrow import trials_to_arrow

    return trials_to_arrow(trials)


def _post_arrow(server, body: bytes, params=None, model="tiny-om"):
    from morphid.schemas.recording_arrow import ARROW_STREAM

    return httpx.post(
        f"{server.url}/v1/models/{model}/predict",
        content=body,
        params=params,
        headers={"Content-Type": ARROW_STREAM},
        timeout=60,
    )


def test_an_arrow_body_gets_the_json_answer_with_its_options_in_the_query(served):
    server, model, dataset = served
    code = sorted(model.split().test)[0]
    trials = robot_trials(dataset, code)
    by_json = _post(
        server,
        "/v1/models/tiny-om/predict",
        {**recording_json(trials), "top_k": 2, "include_latent": True, "version": model.version},
    ).json()
    response = _post_arrow(server, _arrow(trials), {"top_k": 2, "include_latent": "true", "version": model.version})
    assert response.status_code == 200, response.text
    by_arrow = response.json()
    assert by_arrow["code"] == by_json["code"] and by_arrow["windows"] == 4 and len(by_arrow["leg"]["top_k"]) == 2
    assert math.isclose(by_arrow["confidence"], by_json["confidence"], rel_tol=1e-4)
    assert np.allclose(by_arrow["latent"], by_json["latent"], atol=1e-5)
    euler = {k: v for k, v in trials.items() if k != "base_orientation"}
    euler["base_euler"] = euler_from_quaternion(trials["base_orientation"])
    assert _post_arrow(server, _arrow(euler), {"version": model.version}).json()["code"] == by_json["code"]


def _compressed(trials: dict, rows: int) -> bytes:
    """A zstd-compressed stream of `rows` copies of the first trial: a few kB that would
    decompress to rows x 8 kB."""
    import pyarrow as pa

    table = pa.ipc.open_stream(_arrow({k: np.repeat(v[:1], rows, axis=0) for k, v in trials.items()})).read_all()
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema, options=pa.ipc.IpcWriteOptions(compression="zstd")) as writer:
        writer.write_table(table)
    return sink.getvalue().to_pybytes()


def _file_format(trials: dict) -> bytes:
    import pyarrow as pa

    table = pa.ipc.open_stream(_arrow(trials)).read_all()
    sink = pa.BufferOutputStream()
    with pa.ipc.new_file(sink, table.schema) as writer:
        writer.write_table(table)
    return sink.getvalue().to_pybytes()


def _with(trials: dict, **changes) -> dict:
    return {k: v for k, v in {**trials, **changes}.items() if v is not None}


def _nan(array: np.ndarray) -> np.ndarray:
    array = array.copy()
    array[1, 5, 2] = np.nan
    return array


@pytest.mark.parametrize(
    "body, status, fragment",
    [
        (lambda t: b"not arrow at all", 422, "not an Arrow IPC stream"),
        (lambda t: b"", 422, "the body is empty"),
        (lambda t: _arrow(t)[:3000], 422, "the stream breaks off"),
        (lambda t: _file_format(t), 422, "Arrow IPC file"),
        (lambda t: _arrow(_with(t, code=np.zeros((4, 1, 1)))), 422, "unexpected columns ['code']"),
        (lambda t: _arrow(_with(t, joint_positions=None)), 422, "missing columns ['joint_positions']"),
        (lambda t: _arrow(_with(t, base_euler=np.zeros((4, 33, 3)))), 422, "exactly one of base_orientation"),
        (lambda t: _arrow(_with(t, targets=t["targets"][:, :16])), 422, "column targets holds 192 numbers per trial"),
        (
            lambda t: _arrow(_with(t, base_position=_nan(t["base_position"]))),
            422,
            "base_position contains NaN or inf (first in trial 1, row 5, column 2)",
        ),
        (lambda t: _arrow({k: np.repeat(v[:1], 101, axis=0) for k, v in t.items()}), 422, "at most 100 trials"),
        (lambda t: _compressed(t, 5000), 422, "at most 100 trials"),
        (lambda t: _arrow(t) + bytes(1_000_000), 413, "over this server's limit"),
    ],
)
def test_malformed_arrow_bodies_get_4xx_naming_the_problem(served, body, status, fragment):
    server, model, dataset = served
    response = _post_arrow(server, body(robot_trials(dataset, sorted(model.split().test)[0])))
    assert response.status_code == status, response.text
    assert fragment in response.text


def test_other_content_types_and_json_with_query_options_are_refused(served):
    server, model, dataset = served
    body = recording_json(robot_trials(dataset, sorted(model.split().test)[0]))
    text = httpx.post(
        f"{server.url}/v1/models/tiny-om/predict", content=json.dumps(body), headers={"Content-Type": "text/plain"}
    )
    assert text.status_code == 415 and "application/vnd.apache.arrow.stream" in text.text
    query = httpx.post(f"{server.url}/v1/models/tiny-om/predict", params={"top_k": 2}, json=body, timeout=60)
    assert query.status_code == 422 and "top_k" in query.text and "Arrow body" in query.text
    bad_option = _post_arrow(server, _arrow(robot_trials(dataset, sorted(model.split().test)[0])), {"top_k": 0})
    assert bad_option.status_code == 422 and "top_k" in bad_option.text


def test_concurrent_requests_share_forward_passes_and_each_gets_its_own_answer(served):
    """Every robot asked 4 times at once, interleaved: a batched pass that mixed up whose
    windows are whose would give some request another robot's answer."""
    server, model, dataset = served
    codes = sorted(model.split().train | model.split().test)
    bodies = {code: _arrow(robot_trials(dataset, code)) for code in codes}
    alone = {code: _post_arrow(server, body).json() for code, body in bodies.items()}
    asked = [code for _ in range(4) for code in codes]
    with concurrent.futures.ThreadPoolExecutor(16) as pool:
        answers = list(pool.map(lambda code: _post_arrow(server, bodies[code]).json(), asked))
    for code, answer in zip(asked, answers):
        assert answer["code"] == alone[code]["code"]
        assert math.isclose(answer["confidence"], alone[code]["confidence"], rel_tol=1e-4)


def test_predict_cli_asks_a_server_with_arrow(served, capsys):
    server, model, dataset = served
    shard = dataset.shard_paths()[0]
    reference = f"tiny-om:{model.version}"
    assert main(["predict", "--model", reference, "--home", str(server.home), shard]) == 0
    here = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert main(["predict", "--model", reference, "--server", server.url, "--top-k", "2", shard]) == 0
    remote = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["code"] for r in remote] == [h["code"] for h in here] and [r["true_code"] for r in remote] == [
        h["true_code"] for h in here
    ]
    assert all(len(r["leg"]["top_k"]) == 2 for r in remote)
    assert main(["predict", "--model", "missing", "--server", server.url, shard]) == 2
    assert "HTTP 404" in capsys.readouterr().err


def test_openapi_documents_both_predict_bodies(served):
    server, _, _ = served
    operation = httpx.get(f"{server.url}/openapi.json").json()["paths"]["/v1/models/{name}/predict"]["post"]
    content = operation["requestBody"]["content"]
    assert set(content) == {"application/json", "application/vnd.apache.arrow.stream"}
    json_schema = content["application/json"]["schema"]
    assert {"trials", "features", "top_k"} <= set(json_schema["properties"]) and "$ref" not in json.dumps(json_schema)
    assert "targets" in content["application/vnd.apache.arrow.stream"]["schema"]["description"]
    assert {p["name"] for p in operation["parameters"] if p["in"] == "query"} == {
        "version",
        "top_k",
        "include_urdf",
        "include_latent",
    }
