"""The job database's Alembic migrations: a database made by an earlier morphid upgrades
in place, on a real SQLite file, and `morphid serve` does it at start."""

from datetime import UTC, datetime

import httpx
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from morphid.services import migrations
from morphid.services.store import Base, JobStore

from tests.server import Server

TOKEN = "migration-token"


def _engine(path):
    return sa.create_engine(f"sqlite:///{path}")


def _insert_job(engine, job_id: str, seq: int, state: str, dataset_id: str) -> None:
    """A generate job as the 0002 schema stored it (no ORM: the models are today's)."""
    jobs = sa.Table("jobs", sa.MetaData(), autoload_with=engine)
    now = datetime.now(UTC)
    with engine.begin() as connection:
        connection.execute(
            jobs.insert().values(
                id=job_id,
                seq=seq,
                kind="generate",
                state=state,
                spec={"kind": "generate", "robots": 1, "seed": seq},
                spec_hash="0" * 64,
                dataset_id=dataset_id,
                created_at=now,
                finished_at=now if state == "succeeded" else None,
                shards_total=0,
                shards_done=0,
                robots_total=0,
                robots_done=0,
                cancel_requested=False,
                epochs_done=0,
                epochs_total=0,
            )
        )


def test_migrations_build_the_schema_the_models_describe(tmp_path):
    engine = _engine(tmp_path / "jobs.db")
    migrations.upgrade(engine)
    with engine.connect() as connection:
        assert compare_metadata(MigrationContext.configure(connection), Base.metadata) == []


def test_a_database_made_before_alembic_is_recognised_and_upgraded(tmp_path):
    """create_all of the first schema (no epochs columns, no alembic_version) -> head."""
    engine = _engine(tmp_path / "jobs.db")
    migrations.upgrade(engine, migrations.FIRST)
    with engine.begin() as connection:
        connection.exec_driver_sql("DROP TABLE alembic_version")
    migrations.upgrade(engine)
    columns = {c["name"] for c in sa.inspect(engine).get_columns("jobs")}
    assert {"epochs_done", "epochs_total"} <= columns
    assert "dataset_owners" in sa.inspect(engine).get_table_names()


def test_serve_upgrades_a_previous_database_and_its_jobs_survive(tmp_path):
    """0002 (the schema before dataset owners) holding a succeeded job and, as earlier
    versions allowed, a queued job writing the same dataset id: after `morphid serve`
    the succeeded job owns the id, the duplicate is cancelled without touching the
    committed folder, and a new claim of the id is refused by the database's owner."""
    home = tmp_path / "home"
    home.mkdir()
    engine = _engine(home / "jobs.db")
    migrations.upgrade(engine, migrations.EPOCHS)
    _insert_job(engine, "00000000-0000-4000-8000-000000000001", 1, "succeeded", "legacy")
    _insert_job(engine, "00000000-0000-4000-8000-000000000002", 2, "queued", "legacy")
    committed = home / "datasets" / "legacy" / "meta" / "info.json"
    committed.parent.mkdir(parents=True)
    committed.write_text("{}")  # stands for the succeeded job's commit
    engine.dispose()

    server = Server(home, MORPHID_API_TOKEN=TOKEN).start()
    try:
        first = httpx.get(f"{server.url}/v1/jobs/00000000-0000-4000-8000-000000000001").json()
        assert first["state"] == "succeeded" and first["spec"]["seed"] == 1
        duplicate = httpx.get(f"{server.url}/v1/jobs/00000000-0000-4000-8000-000000000002").json()
        assert (
            duplicate["state"] == "cancelled"
            and "00000000-0000-4000-8000-000000000001 owns dataset 'legacy'" in duplicate["error"]
        )
        claim = httpx.post(
            f"{server.url}/v1/jobs",
            json={"kind": "generate", "robots": 1, "dataset_id": "legacy"},
            headers={"Authorization": f"Bearer {TOKEN}"},
        )
        assert (
            claim.status_code == 409 and "legacy" in claim.text and "00000000-0000-4000-8000-000000000001" in claim.text
        )
        assert committed.exists()
    finally:
        server.stop()
    with _engine(home / "jobs.db").connect() as connection:
        assert connection.exec_driver_sql("SELECT version_num FROM alembic_version").scalar() == "0004"


def test_the_database_numbers_jobs_after_the_upgrade_continuing_the_old_order(tmp_path):
    """0003 kept `seq` as a plain column the store counted up; from 0004 the database
    numbers jobs itself, after the ones already there, and the cursors' order stands."""
    engine = _engine(tmp_path / "jobs.db")
    migrations.upgrade(engine, "0003")
    _insert_job(engine, "00000000-0000-4000-8000-000000000001", 1, "succeeded", "old-a")
    _insert_job(engine, "00000000-0000-4000-8000-000000000007", 7, "failed", "old-b")
    engine.dispose()
    store = JobStore(f"sqlite:///{tmp_path / 'jobs.db'}")  # upgrades to head
    first, _ = store.submit("generate", {"kind": "generate", "robots": 1}, None, None, writes_dataset=True)
    second, _ = store.submit("train", {"kind": "train", "dataset_id": "old-a"}, None, None)
    assert (first.seq, second.seq) == (8, 9)
    page = store.list(limit=3)
    assert [j.id for j in page.jobs] == [second.id, first.id, "00000000-0000-4000-8000-000000000007"]
    assert [j.id for j in store.list(limit=3, cursor=page.next_cursor).jobs] == ["00000000-0000-4000-8000-000000000001"]
    store.close()
