"""Dataset ids have one owner, and failures clean up: a real coordinator (uvicorn, local Ray,
SQLite), real failing shards and a real failing commit."""

import json
import sqlite3
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pyarrow.parquet as pq
import pytest
from morphid.schemas.jobs import JobState
from morphid.services.cli import main
from morphid.services.client import Client
from morphid.services.jobs import discard_output
from morphid.services.settings import Settings
from morphid.services.store import JobStore
from morphid.trainer.dataset import Dataset

from tests.server import Server

TOKEN = "failure-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
BABBLING = {"trials": 1, "steps": 1}


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("home"), MORPHID_API_TOKEN=TOKEN, MORPHID_MAX_SHARD_ATTEMPTS="1").start()
    yield s
    s.stop()


@pytest.fixture
def client(server):
    return Client(server.url, TOKEN)


def _generate(dataset_id: str, robots: int = 1, seed: int = 3) -> dict:
    return {
        "kind": "generate",
        "robots": robots,
        "seed": seed,
        "shard_size": 1,
        "dataset_id": dataset_id,
        "babbling": BABBLING,
    }


def _shards(server, job_id: str) -> list[tuple[int, str, int]]:
    """(index, state, attempts) of the job's shards, read from the coordinator's SQLite file."""
    with sqlite3.connect(f"file:{server.home / 'jobs.db'}?mode=ro", uri=True) as db:
        return db.execute(
            'SELECT "index", state, attempts FROM shards WHERE job_id = ? ORDER BY "index"', (job_id,)
        ).fetchall()


def _files(root) -> dict[str, tuple[int, int]]:
    """Each shard file's (inode, mtime in ns): the same pair means the file was not rewritten."""
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in sorted((root / "data").glob("*.parquet"))}


def test_concurrent_claims_of_one_dataset_id_get_one_job(server, client):
    def post(seed: int) -> httpx.Response:
        return httpx.post(f"{server.url}/v1/jobs", json=_generate("contested", seed=seed), headers=AUTH, timeout=60)

    with ThreadPoolExecutor(12) as pool:
        responses = list(pool.map(post, range(12)))
    assert sorted(r.status_code for r in responses) == [202] + [409] * 11, [r.text for r in responses]
    winner = next(r.json()["id"] for r in responses if r.status_code == 202)
    assert all("contested" in r.text and winner in r.text for r in responses if r.status_code == 409)
    client.cancel(winner)
    assert client.wait(winner, timeout_s=60, poll_s=0.2)["state"] == "cancelled"
    assert {state for _, state, _ in _shards(server, winner)} <= {"cancelled", "done"}  # none left 'running'
    again = httpx.post(f"{server.url}/v1/jobs", json=_generate("contested", seed=99), headers=AUTH)
    assert again.status_code == 202, again.text  # a cancel frees the id
    client.cancel(again.json()["id"])


def test_a_cancel_deletes_only_uncommitted_files_it_owns(tmp_path):
    """A dataset committed into a job's folder by someone else (e.g. `morphid generate
    --out`) survives that job's cancel; the job's own partial output does not."""
    settings = Settings(home=tmp_path)
    store = JobStore(settings.db_url)
    partial, _ = store.submit("generate", _generate("partial"), "partial", None, writes_dataset=True)
    committed, _ = store.submit("generate", _generate("committed"), "committed", None, writes_dataset=True)
    (tmp_path / "datasets" / "partial" / "data").mkdir(parents=True)
    (tmp_path / "datasets" / "committed" / "meta").mkdir(parents=True)
    (tmp_path / "datasets" / "committed" / "meta" / "info.json").write_text("{}")
    for job in (partial, committed):
        discard_output(store, settings, job)
        assert store.end(job.id, JobState.CANCELLED, was=JobState.QUEUED)
    assert not (tmp_path / "datasets" / "partial").exists()
    assert (tmp_path / "datasets" / "committed" / "meta" / "info.json").exists()
    assert store.dataset_owner("partial") is None and store.dataset_owner("committed") is None  # both ids free


def test_an_id_the_commit_would_refuse_is_refused_at_submission(server):
    response = httpx.post(f"{server.url}/v1/jobs", json=_generate("a..b"), headers=AUTH)
    assert response.status_code == 422 and "dataset_id" in response.text


def test_a_failed_commit_keeps_the_shards_and_a_retry_commits_them(server, client, capsys):
    """meta/ made a plain file: the commit fails as the OS refuses the folder (root ignores a
    read-only folder), and nobody else may claim the id meanwhile."""
    root = server.home / "datasets" / "full-disk"
    root.mkdir(parents=True)
    (root / "meta").write_text("in the way")
    job = client.submit(_generate("full-disk", robots=2))
    failed = client.wait(job["id"], timeout_s=300, poll_s=0.5)
    assert failed["state"] == "failed" and "finishing failed" in failed["error"] and "retry" in failed["error"]
    assert str(server.home) not in failed["error"] and "directory 'datasets/full-disk/meta'" in failed["error"]
    assert _shards(server, job["id"]) == [(0, "done", 1), (1, "done", 1)]
    shard_files = _files(root)
    assert len(shard_files) == 2
    taken = httpx.post(f"{server.url}/v1/jobs", json=_generate("full-disk", seed=4), headers=AUTH)
    assert taken.status_code == 409 and job["id"] in taken.text and "retry" in taken.text

    (root / "meta").unlink()
    assert main(["jobs", "--server", server.url, "--token", TOKEN, "retry", job["id"], "--wait", "--json"]) == 0
    final = json.loads(capsys.readouterr().out)
    assert final["id"] == job["id"] and final["state"] == "succeeded", final
    assert _files(root) == shard_files and _shards(server, job["id"]) == [(0, "done", 1), (1, "done", 1)]
    assert Dataset.open(root, verify=True).info.counts.robots == 2
    assert httpx.post(f"{server.url}/v1/jobs/{job['id']}/retry", headers=AUTH).status_code == 409


def test_cancelling_a_failed_job_deletes_its_shards_and_frees_the_id(server, client):
    root = server.home / "datasets" / "given-up"
    root.mkdir(parents=True)
    (root / "meta").write_text("in the way")
    job = client.submit(_generate("given-up"))
    assert client.wait(job["id"], timeout_s=300, poll_s=0.5)["state"] == "failed"
    assert client.cancel(job["id"])["state"] == "cancelled"
    assert not root.exists() and _shards(server, job["id"]) == [(0, "done", 1)]
    again = httpx.post(f"{server.url}/v1/jobs", json=_generate("given-up", seed=8), headers=AUTH)
    assert again.status_code == 202, again.text
    client.cancel(again.json()["id"])


def test_a_failed_shard_stops_the_jobs_other_shards(server, client):
    """An identify job on a dataset whose small second shard has one byte flipped in its
    largest column (the plan still reads its robot_index; the task's sha256 check refuses
    it): that shard fails at once (one attempt on this server), the job fails, the first
    shard (3 robots to identify) is stopped mid-run, no shard row stays 'running', and
    the stored error names no server path."""
    spec = {**_generate("victim", robots=4, seed=6), "shard_size": 3, "babbling": {"trials": 2, "steps": 2}}
    made = client.wait(client.submit(spec)["id"], timeout_s=300, poll_s=0.5)
    assert made["state"] == "succeeded", made
    shard = server.home / "datasets" / "victim" / "data" / "shard-00001.parquet"
    group = pq.ParquetFile(shard).metadata.row_group(0)
    largest = max((group.column(j) for j in range(group.num_columns)), key=lambda c: c.total_compressed_size)
    data = bytearray(shard.read_bytes())
    data[largest.data_page_offset + largest.total_compressed_size - 1] ^= 0xFF  # the last byte of its page data
    shard.write_bytes(bytes(data))
    job = client.submit({"kind": "identify", "dataset_id": "victim"})
    final = client.wait(job["id"], timeout_s=300, poll_s=0.2)
    assert final["state"] == "failed" and final["error"].startswith("shard 1: "), final
    assert (
        "ShardIntegrityError" in final["error"]
        and "(datasets/victim/data/shard-00001.parquet is corrupted" in final["error"]
    )
    assert str(server.home) not in final["error"] and "/tmp" not in final["error"]
    states = dict((index, state) for index, state, _ in _shards(server, job["id"]))
    assert states == {0: "queued", 1: "queued"}, states  # shard 0 was stopped mid-run, waiting for a retry
    time.sleep(3)  # a shard that was not stopped would go on to write its results
    assert not (server.home / "results" / job["id"] / "shard-00000.parquet").exists()
