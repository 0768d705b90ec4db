"""The job database's schema, as Alembic migrations: `upgrade` brings any database this
morphid or an earlier one made to the current revision, so a deployment keeps its jobs
across upgrades. `morphid serve` runs it at start."""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config
from sqlalchemy import inspect
from sqlalchemy.engine import Connection, Engine

HERE = Path(__file__).parent
FIRST, EPOCHS = "0001", "0002"  # the revisions databases made before Alembic match


def config(connection: Connection) -> Config:
    """Alembic's config, in code: the migrations ship inside the package, no alembic.ini."""
    cfg = Config()
    cfg.set_main_option("script_location", str(HERE))
    cfg.attributes["connection"] = connection
    return cfg


def unversioned_revision(connection: Connection) -> str | None:
    """The revision of a database made by create_all before Alembic (no alembic_version
    table): the first schema, or the first with train jobs' epochs; None for the others."""
    tables = inspect(connection).get_table_names()
    if "jobs" not in tables or "alembic_version" in tables:
        return None
    columns = {c["name"] for c in inspect(connection).get_columns("jobs")}
    return EPOCHS if "epochs_done" in columns else FIRST


def upgrade(engine: Engine, revision: str = "head") -> None:
    with engine.begin() as connection:
        cfg = config(connection)
        if (baseline := unversioned_revision(connection)) is not None:
            command.stamp(cfg, baseline)
        command.upgrade(cfg, revision)
