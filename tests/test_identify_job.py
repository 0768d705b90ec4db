"""identify jobs: a real coordinator identifies a dataset's robots with no trained model."""

import json
import subprocess

import httpx
import pyarrow.parquet as pq
import pytest
from morphid.schemas.morphology import RobotCode
from morphid.services.client import Client
from morphid.trainer.dataset import Dataset

from tests.server import MORPHID, module_server  # noqa: F401 (the module's `server` fixture)

TINY = {"kind": "generate", "robots": 2, "seed": 5, "shard_size": 1, "babbling": {"trials": 1, "steps": 1}}


@pytest.fixture(scope="module")
def client(server):
    return Client(server.url)


@pytest.fixture(scope="module")
def dataset_id(client):
    job = client.wait(client.submit(TINY)["id"], timeout_s=300, poll_s=0.5)
    assert job["state"] == "succeeded", job
    return job["result"]["dataset_id"]


def test_identify_job_identifies_every_robot_exactly(server, client, dataset_id):
    """One gait cycle a robot is little geometry to certify from; the dataset comes from the
    simulator's own world, so the job says so and a replay may certify too."""
    spec = {"kind": "identify", "dataset_id": dataset_id, "identify": {"dynamics": "simulator"}}
    final = client.wait(client.submit(spec)["id"], timeout_s=300, poll_s=0.5)
    assert final["state"] == "succeeded", final
    assert final["progress"]["robots_done"] == final["progress"]["robots_total"] == 2
    assert final["progress"]["shards_done"] == final["progress"]["shards_total"] == 2  # one per dataset shard
    result = final["result"]
    assert result["results"] == f"results/{final['id']}/results.parquet"  # relative to the home
    table = pq.read_table(server.home / result["results"]).to_pandas()
    assert len(table) == 2 and list(table.robot_index) == [0, 1]
    assert (table.identified_code == table.code).all() and table.certified.all() and table.correct.all()
    assert (table.stopped == "certified").all() and all("replay" in e for e in table.evidence)
    legs = json.loads(table.legs_top5[0])
    assert len(legs) == 2 and all(len(leg) == 5 for leg in legs)
    metrics = result["metrics"]
    assert metrics["count"] == 2 and metrics["exact_rate"] == 1.0 and metrics["tot_acc"] == 1.0
    assert metrics["certified_rate"] == 1.0 and metrics["wrong_certified"] == 0 and metrics["seconds_p50"] > 0
    written = json.loads((server.home / result["metrics_file"]).read_text())
    assert written["metrics"] == metrics


def test_an_identify_job_can_ignore_the_datasets_positions(server, client, dataset_id):
    """A dataset of robots with an IMU and no camera: the job identifies from orientation
    and joints alone (one gait cycle a robot: whatever is certified says proprioception)."""
    spec = {"kind": "identify", "dataset_id": dataset_id, "identify": {"ignore_base_position": True}}
    final = client.wait(client.submit(spec)["id"], timeout_s=300, poll_s=0.5)
    assert final["state"] == "succeeded", final
    assert final["result"]["settings"]["ignore_base_position"] is True
    table = pq.read_table(server.home / final["result"]["results"]).to_pandas()
    assert len(table) == 2 and (table.replays == 0).all()
    assert (table.time_offset_s.abs() < 0.01).all()  # estimated: the IMU and the encoders in step
    assert all(list(e) == (["proprioception"] if c else []) for e, c in zip(table.evidence, table.certified))


def test_cli_identifies_a_chosen_robot(server, dataset_id):
    code = Dataset.open(server.home / "datasets" / dataset_id).robots().column("code")[1].as_py()
    spec = {"kind": "identify", "dataset_id": dataset_id, "robots": [code], "trials_per_robot": 1}
    done = subprocess.run(
        [MORPHID, "jobs", "--server", server.url, "submit", json.dumps(spec), "--wait", "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    job = json.loads(done.stdout)
    assert job["state"] == "succeeded" and job["progress"]["shards_total"] == 1 and job["result"]["robots"] == 1
    shown = subprocess.run(
        [MORPHID, "jobs", "--server", server.url, "show", job["id"]], capture_output=True, text=True, timeout=60
    )
    assert f"job {job['id']} (identify) succeeded" in shown.stdout
    assert "identified 1 robots" in shown.stdout and "exact 1.000" in shown.stdout
    table = pq.read_table(server.home / job["result"]["results"])
    assert table.column("identified_code").to_pylist() == [code]


@pytest.mark.parametrize(
    "spec, field, says",
    [
        ({"dataset_id": "no-such-dataset"}, "dataset_id", "no committed dataset"),
        ({"robots": ["1_2_3"]}, "robots", "1_2_3"),
        ({"robots": ["10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1"]}, "robots", "not robots of dataset"),
        ({"model": "no-such-model"}, "model", "no-such-model"),
        ({"version": 2}, "", "without a model"),
        ({"identify": {"max_replays": 0}}, "max_replays", "max_replays"),
    ],
)
def test_bad_identify_jobs_are_422_naming_the_problem(server, dataset_id, spec, field, says):
    response = httpx.post(f"{server.url}/v1/jobs", json={"kind": "identify", "dataset_id": dataset_id, **spec})
    assert response.status_code == 422, response.text
    assert field in json.dumps(response.json()["detail"][0]["loc"]) and says in response.text
    assert str(server.home) not in response.text  # no server paths


def test_a_classifier_becomes_a_prior_the_identifier_accepts(server, dataset_id):
    """The prior path without a trained model: an untrained classifier's heads as log-probabilities."""
    import numpy as np
    from morphid.schemas.dataset_format import column_array
    from morphid.services.identify_task import RAW_COLUMNS, _prior
    from morphid.trainer.models import build_model
    from morphid.trainer.predict import Predictor
    from morphid.workers.identify import Trial, identify
    from morphid.workers.sim import PhysicsSession

    dataset = Dataset.open(server.home / "datasets" / dataset_id)
    table = dataset.trials(["code", *RAW_COLUMNS]).slice(0, 1)
    arrays = {name: column_array(table, name).astype(np.float64) for name in RAW_COLUMNS}
    window = arrays["targets"].shape[1]
    predictor = Predictor(build_model("om", 8, window, np.zeros(30), np.ones(30)), window)
    prior = _prior(predictor, arrays)
    assert prior.leg.shape == (30,) and prior.joints.shape == (6, 12)
    assert np.allclose(np.exp(prior.leg).sum(), 1) and np.allclose(np.exp(prior.joints).sum(axis=1), 1)
    trials = [Trial(*(arrays[name][0] for name in RAW_COLUMNS))]
    result = identify(PhysicsSession(), trials, prior=prior)
    assert str(result.code) == table.column("code")[0].as_py() and result.certified


def test_a_datasets_robot_renders_in_the_posture_the_dataset_stores(server, dataset_id):
    """Not a new posture search (its own random stream may find none, or another): the
    rest posture the robot was filtered and babbled in, as meta/robots.parquet stores it."""
    from morphid.services.recordings import stored_postures
    from morphid.workers.render import standing_png
    from morphid.workers.sim import PhysicsSession

    dataset = Dataset.open(server.home / "datasets" / dataset_id)
    code, posture = next(iter(stored_postures(dataset).items()))
    answer = httpx.get(f"{server.url}/v1/datasets/{dataset_id}/robots/{code}/image.png", timeout=120)
    assert answer.status_code == 200 and answer.headers["content-type"] == "image/png"
    with PhysicsSession() as session:
        assert answer.content == standing_png(session, RobotCode.parse(code), posture)
    other = "10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1"
    missing = httpx.get(f"{server.url}/v1/datasets/{dataset_id}/robots/{other}/image.png", timeout=120)
    assert missing.status_code == 404 and "is not a robot of dataset" in missing.text
