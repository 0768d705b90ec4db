"""Coordinator settings, from the environment (MORPHID_*) or a .env file."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

DEFAULT_HOME = Path.home() / ".morphid"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="MORPHID_", env_file=".env", extra="ignore")

    home: Path = Field(DEFAULT_HOME, description="datasets/, models/, jobs.db and logs live here")
    database_url: str | None = Field(None, description="SQLAlchemy URL; default sqlite:///<home>/jobs.db")
    ray_address: str | None = Field(None, description="join this Ray cluster; default: start a local Ray")
    ray_num_cpus: int | None = Field(None, ge=1, description="CPUs of the local Ray (default: all)")
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    api_token: str | None = Field(
        None,
        min_length=1,
        description="when set, every POST needs 'Authorization: Bearer <token>' (an empty one is refused)",
    )
    max_robots_per_job: int = Field(100_000, ge=1)
    max_trials_per_robot: int = Field(100, ge=1)
    max_steps_per_trial: int = Field(100, ge=1)
    max_request_bytes: int = Field(1_000_000, ge=1024)
    max_identify_request_bytes: int = Field(
        32 * 2**20,
        ge=1024,
        description="POST /v1/identify's body limit: a robot's timed log is megabytes (a minute at 100 and 200 Hz "
        "~5 MB of JSON, against ~100 kB on the sub-step clock)",
    )
    max_shards_in_flight: int | None = Field(None, ge=1, description="default: the CPUs Ray has")
    max_shard_attempts: int = Field(3, ge=1)
    dispatch_interval_s: float = Field(0.5, gt=0)
    render_concurrency: int = Field(
        2, ge=1, description="robot pictures rendered at once (Ray tasks); more requests get 503"
    )
    render_cache_bytes: int = Field(
        64 * 2**20, ge=0, description="memory for rendered pictures, least recently used dropped first"
    )
    identify_concurrency: int | None = Field(
        None, ge=1, description="identify requests run at once (a Ray worker each); default: the CPUs Ray has"
    )
    identify_waiting: int = Field(
        8, ge=0, description="identify requests waiting for a turn, first come first served; more get 503"
    )
    predict_in_flight: int = Field(
        256, ge=1, description="predict and verify requests in flight at once (each holds its body); more get 503"
    )
    api_threads: int = Field(
        4, ge=1, description="threads serving blocking endpoints (database reads, predict); more only convoy on the GIL"
    )
    predict_batch_windows: int = Field(
        256,
        ge=1,
        description="windows that concurrent predict and verify requests "
        "share in one forward pass at most (1: every request alone)",
    )
    predict_threads: int = Field(
        1,
        ge=1,
        description="torch threads of one forward pass; one pass runs at a time "
        "per model, and more threads fight the request handlers for the cores",
    )

    @property
    def db_url(self) -> str:
        return self.database_url or f"sqlite:///{self.home / 'jobs.db'}"

    @property
    def datasets_dir(self) -> Path:
        return self.home / "datasets"

    @property
    def models_dir(self) -> Path:
        return self.home / "models"

    @property
    def samples_dir(self) -> Path:
        return self.home / "samples"

    @property
    def results_dir(self) -> Path:
        """results/<job id>/: what identify jobs write"""
        return self.home / "results"
