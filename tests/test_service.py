"""The coordinator with a real uvicorn server on 127.0.0.1, real Ray, a real SQLite file."""

import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import httpx
import pytest
from morphid.services.client import ApiError, Client
from morphid.trainer.dataset import Dataset

from tests.server import Server, free_port

TOKEN = "test-token"
TINY = {"kind": "generate", "robots": 2, "seed": 5, "shard_size": 1, "babbling": {"trials": 1, "steps": 1}}
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("home"), MORPHID_API_TOKEN=TOKEN).start()
    yield s
    s.stop()


@pytest.fixture
def client(server):
    return Client(server.url, TOKEN)


def _wait_for(predicate, timeout_s=120, poll_s=0.2):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll_s)
    raise TimeoutError("condition not met")


def test_generate_job_runs_to_success_and_the_dataset_reads(server, client):
    response = httpx.post(f"{server.url}/v1/jobs", json=TINY, headers={"Authorization": f"Bearer {TOKEN}"})
    assert response.status_code == 202
    job = response.json()
    assert response.headers["location"] == f"/v1/jobs/{job['id']}"
    final = client.wait(job["id"], timeout_s=300, poll_s=0.5)
    assert final["state"] == "succeeded", final
    assert final["progress"]["robots_done"] == 2 and final["progress"]["shards_done"] == 2
    dataset_id = final["result"]["dataset_id"]
    shown = client.get(f"/v1/datasets/{dataset_id}")
    assert shown["robots"] == 2 and shown["trials"] == 2
    assert dataset_id in [d["id"] for d in client.get("/v1/datasets")]
    data = Dataset.open(server.home / "datasets" / dataset_id, verify=True).arrays()
    assert data["features"].shape == (2, 16, 33)  # the spec's 30 features and the base's pose
    listed = client.jobs(state="succeeded")["jobs"]
    assert job["id"] in [j["id"] for j in listed]


def test_a_randomised_generate_job_stores_each_robots_world(server, client):
    world = {"ground_friction": {"low": 0.6, "high": 1.5}, "motor_force": {"low": 0.7, "high": 1.0}}
    final = client.wait(client.submit({**TINY, "seed": 11, "world": world})["id"], timeout_s=300, poll_s=0.5)
    assert final["state"] == "succeeded", final
    dataset = Dataset.open(server.home / "datasets" / final["result"]["dataset_id"], verify=True)
    robots = dataset.robots().to_pandas()
    assert robots.ground_friction.between(0.6, 1.5).all() and robots.motor_force.between(0.7, 1.0).all()
    assert (robots.foot_friction == 1.0).all() and robots.ground_friction.is_unique
    assert dataset.info.generation.world.ground_friction.low == 0.6


def test_an_empty_idempotency_key_is_refused_and_times_keep_their_zone(server):
    headers = {"Authorization": f"Bearer {TOKEN}", "Idempotency-Key": ""}
    assert httpx.post(f"{server.url}/v1/jobs", json=TINY, headers=headers).status_code == 422
    job = httpx.post(
        f"{server.url}/v1/jobs", json={**TINY, "seed": 77}, headers={"Authorization": f"Bearer {TOKEN}"}
    ).json()
    again = httpx.get(f"{server.url}/v1/jobs/{job['id']}").json()
    assert again["created_at"] == job["created_at"] and again["created_at"].endswith(("Z", "+00:00"))


def test_idempotency_key(server, client):
    spec = {**TINY, "seed": 6}
    first = client.submit(spec, idempotency_key="abc")
    again = httpx.post(
        f"{server.url}/v1/jobs", json=spec, headers={"Authorization": f"Bearer {TOKEN}", "Idempotency-Key": "abc"}
    )
    assert again.status_code == 200 and again.json()["id"] == first["id"]
    other = httpx.post(
        f"{server.url}/v1/jobs",
        json={**spec, "seed": 7},
        headers={"Authorization": f"Bearer {TOKEN}", "Idempotency-Key": "abc"},
    )
    assert other.status_code == 409 and "different body" in other.json()["detail"]
    client.cancel(first["id"])


def test_mutations_need_the_token(server):
    assert httpx.post(f"{server.url}/v1/jobs", json=TINY).status_code == 401
    assert httpx.post(f"{server.url}/v1/jobs", json=TINY, headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert httpx.post(f"{server.url}/v1/jobs/x/cancel").status_code == 401
    assert httpx.get(f"{server.url}/v1/jobs").status_code == 200  # reading needs none


@pytest.mark.parametrize(
    "body, status, field",
    [
        (b"{not json", 422, ""),
        ({"kind": "paint", "robots": 2}, 422, "kind"),
        ({"kind": "generate", "robots": 0}, 422, "robots"),
        ({"kind": "generate", "robots": 2, "speed": 3}, 422, "speed"),
        ({"kind": "generate", "robots": 2, "babbling": {"trials": 0}}, 422, "trials"),
        ({"kind": "generate", "robots": 2, "dataset_id": "../etc"}, 422, "dataset_id"),
        ({"kind": "generate", "robots": 10_000_000}, 422, "robots"),
        ({"kind": "generate", "robots": 200_000}, 413, "robots"),
        ({"kind": "generate", "robots": 2, "babbling": {"trials": 1000}}, 413, "trials"),
        ({"kind": "rollout", "sample_job": "nope"}, 422, "sample_job"),
        (b'{"kind": "generate", "robots": NaN}', 422, "robots"),
        (b'{"kind": "generate", "robots": 2, "seed": 1e400}', 422, "seed"),
        (b'{"kind": "generate", "robots": 2, "babbling": {"gait_ranges": [[-Infinity, 1]]}}', 422, "gait_ranges"),
        ({"kind": "generate", "robots": 2, "babbling": {"gait_ranges": [[-1e308, 1.0]] * 10}}, 422, "gait_ranges"),
        (
            {"kind": "generate", "robots": 2, "world": {"ground_friction": {"low": 1.5, "high": 0.6}}},
            422,
            "ground_friction",
        ),
        (b'{"kind": "generate", "robots": 2, "world": {"motor_force": {"low": NaN}}}', 422, "motor_force"),
        ({"kind": "generate", "robots": 2, "world": {"motor_speed": {"low": 0, "high": 1}}}, 422, "motor_speed"),
        ({"kind": "generate", "robots": 2, "world": {"mass_scale": {"low": -1, "high": 1}}}, 422, "mass_scale"),
        (
            {
                "kind": "rollout",
                "sample_job": "0" * 8 + "-0000-0000-0000-" + "0" * 12,
                "world": {"foot_friction": {"high": 0}},
            },
            422,
            "foot_friction",
        ),
    ],
)
def test_bad_bodies_get_4xx_naming_the_field(server, body, status, field):
    headers = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
    kwargs = {"content": body} if isinstance(body, bytes) else {"json": body}
    response = httpx.post(f"{server.url}/v1/jobs", headers=headers, **kwargs)
    assert response.status_code == status, response.text
    assert field in response.text


def test_oversized_body_is_413(server):
    huge = b'{"kind": "generate", "robots": 2, "pad": "' + b"x" * 2_000_000 + b'"}'
    response = httpx.post(
        f"{server.url}/v1/jobs",
        content=huge,
        headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"},
    )
    assert response.status_code == 413 and "limit" in response.json()["detail"]


def test_bad_paths_are_4xx(server):
    assert httpx.get(f"{server.url}/v1/jobs/nope").status_code == 422  # not a job id
    assert httpx.get(f"{server.url}/v1/jobs/00000000-0000-4000-8000-000000000000").status_code == 404
    assert httpx.get(f"{server.url}/v1/datasets/..%2F..%2Fetc").status_code in (404, 422)
    assert httpx.get(f"{server.url}/v1/datasets/Bad!Id").status_code == 422
    assert httpx.get(f"{server.url}/v1/jobs", params={"cursor": "zzz"}).status_code == 422
    assert (
        httpx.get(f"{server.url}/v1/jobs", params={"cursor": "OTk5OTk5OTk5OTk5OTk5OTk5OTk5OTk5OQ=="}).status_code == 422
    )
    bad = httpx.get(f"{server.url}/v1/robots/1_2_3/urdf")
    assert bad.status_code == 422 and "16 integers" in bad.text


def test_robot_urdf_and_image(server):
    code = "10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1"
    urdf = httpx.get(f"{server.url}/v1/robots/{code}/urdf")
    assert urdf.status_code == 200 and "leg4_joint3" in urdf.text
    image = httpx.get(f"{server.url}/v1/robots/{code}/image.png", timeout=60)
    assert image.status_code == 200 and image.content[:8] == b"\x89PNG\r\n\x1a\n"


def test_health_ready_metrics_docs(server):
    assert httpx.get(f"{server.url}/healthz").json() == {"status": "ok"}
    ready = httpx.get(f"{server.url}/readyz").json()
    assert ready["ready"] and ready["ray"] and ready["database"]
    assert "morphid_http_requests_total" in httpx.get(f"{server.url}/metrics").text
    assert httpx.get(f"{server.url}/docs").status_code == 200
    assert "/v1/jobs" in httpx.get(f"{server.url}/openapi.json").json()["paths"]


def test_cancel_stops_the_job_and_commits_nothing(server, client):
    job = client.submit(
        {"kind": "generate", "robots": 40, "seed": 8, "shard_size": 2, "babbling": {"trials": 2, "steps": 2}}
    )
    _wait_for(lambda: client.job(job["id"])["state"] == "running")
    client.cancel(job["id"])
    final = client.wait(job["id"], timeout_s=60, poll_s=0.2)
    assert final["state"] == "cancelled"
    dataset_id = f"generate-{job['id'][:8]}"
    assert not (server.home / "datasets" / dataset_id / "meta" / "info.json").exists()
    assert httpx.get(f"{server.url}/v1/datasets/{dataset_id}").status_code == 404


def test_sample_then_rollout_equals_generate(server, client):
    spec = {"robots": 2, "seed": 5, "shard_size": 1}
    sample = client.wait(client.submit({"kind": "sample", **spec})["id"], timeout_s=300, poll_s=0.5)
    assert sample["state"] == "succeeded" and sample["result"]["robots"] == 2
    rollout = client.submit({"kind": "rollout", "sample_job": sample["id"], "babbling": TINY["babbling"]})
    rollout = client.wait(rollout["id"], timeout_s=300, poll_s=0.5)
    assert rollout["state"] == "succeeded", rollout
    generated = client.jobs(state="succeeded")["jobs"]
    first = next(j for j in generated if j["spec"]["kind"] == "generate" and j["spec"]["seed"] == 5)
    a = Dataset.open(server.home / "datasets" / rollout["result"]["dataset_id"]).arrays()
    b = Dataset.open(server.home / "datasets" / first["result"]["dataset_id"]).arrays()
    assert a["code"] == b["code"]
    assert (a["features"] == b["features"]).all()


def test_server_killed_mid_job_finishes_after_restart_with_every_robot_once(tmp_path):
    server = Server(tmp_path / "home").start()
    client = Client(server.url)
    try:
        job = client.submit(
            {"kind": "generate", "robots": 6, "seed": 9, "shard_size": 1, "babbling": {"trials": 2, "steps": 2}}
        )
        _wait_for(lambda: 1 <= client.job(job["id"])["progress"]["shards_done"] < 6, timeout_s=300)
        server.kill()
        server.start()
        final = client.wait(job["id"], timeout_s=400, poll_s=0.5)
        assert final["state"] == "succeeded", final
        data = Dataset.open(tmp_path / "home" / "datasets" / final["result"]["dataset_id"], verify=True)
        robots = data.robots().to_pandas()
        assert sorted(robots.robot_index) == list(range(6)) and robots.code.is_unique
        assert data.info.counts.trials == 12
    finally:
        server.stop()


@pytest.mark.cluster
def test_a_job_runs_on_the_two_node_cluster_and_uses_both_nodes(tmp_path):
    """Twice, while a 77-minute benchmark shared the 2 cores, the coordinator stopped
    answering mid-job after a SIGTERM (docs/deploy.md); a coordinator lost mid-job is
    then restarted, and the durable queue must still finish the job on both nodes."""
    script = REPO / "deploy" / "local-cluster.sh"
    cluster_tmp = tempfile.mkdtemp(prefix="mc-", dir="/tmp")  # Ray's socket paths must stay under 108 bytes
    env = {"MORPHID_CLUSTER_TMP": cluster_tmp, "MORPHID_CLUSTER_PORT": str(free_port())}
    full_env = {**os.environ, **env}
    started = subprocess.run([str(script), "start", "1"], env=full_env, capture_output=True, text=True)
    assert started.returncode == 0, started.stderr + Path(cluster_tmp, "head.log").read_text()[-3000:]
    address = started.stdout.strip()
    server = Server(tmp_path / "home", MORPHID_RAY_ADDRESS=address, **env)
    try:
        server.start()
        client = Client(server.url)
        job = client.submit(
            {"kind": "generate", "robots": 8, "seed": 2, "shard_size": 1, "babbling": {"trials": 1, "steps": 1}}
        )  # 8 short shards: both nodes get work even if one joins late
        try:
            final = client.wait(job["id"], timeout_s=400, poll_s=0.5)
        except ApiError:
            server.stop()
            final = Client(server.start().url).wait(job["id"], timeout_s=400, poll_s=0.5)
        assert final["state"] == "succeeded", final
        assert len(final["result"]["nodes"]) == 2, final["result"]
    finally:
        server.stop()
        subprocess.run([str(script), "stop"], env=full_env, check=False)
        shutil.rmtree(cluster_tmp, ignore_errors=True)
