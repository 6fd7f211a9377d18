"""All knobs of the HTTP service in one pydantic-settings class (environment prefix ``PCG_``).

``pcg serve`` flags override the environment, e.g. ``PCG_WORKERS=4`` or ``--workers 4``, and
``PCG_EXECUTOR=tcp://scheduler:8786`` or ``--executor tcp://scheduler:8786`` to run the jobs on a
Dask cluster instead of the local process pool.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from schemas.limits import (
    JOB_TIMEOUT,
    MAX_BODY_BYTES,
    MAX_CUBES_PER_CELL,
    MAX_WALLS,
    TIME_BUDGET_SHARE,
    RequestLimits,
)
from service.local_fanout import available_cpus
from service.units import parse_duration, parse_size

LOCAL_EXECUTOR = "local"
# A Dask scheduler address, protocol://host[:port], with the protocols of Dask's comm layer.
_DASK_ADDRESS = re.compile(r"^(tcp|tls|ws|wss|ucx)://[^\s/]+$")


class Settings(BaseSettings):
    """Service configuration; every field can be set as ``PCG_<NAME>`` in the environment."""

    model_config = SettingsConfigDict(env_prefix="PCG_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    data_dir: Path = Field(default=Path("data"), description="SQLite job store and job files.")
    workers: int = Field(
        default_factory=available_cpus,
        ge=1,
        description="Worker processes of the local pool (a Dask cluster brings its own workers).",
    )
    executor: str = Field(
        default=LOCAL_EXECUTOR,
        description='"local" (a process pool on this machine) or a Dask scheduler address '
        '"tcp://HOST:8786" (jobs run on that cluster; the store and the files stay here).',
    )
    dask_connect_timeout: float = Field(
        default=10.0, gt=0, description="Seconds to wait for the Dask scheduler per attempt."
    )
    dask_result_timeout: float = Field(
        default=60.0, gt=0, description="Seconds to fetch one job's result from the cluster."
    )
    job_timeout: float = Field(
        default=JOB_TIMEOUT, gt=0, description="Wall-clock seconds per attempt."
    )
    worker_retries: int = Field(
        default=1, ge=0, description="Re-runs of a job whose worker process died."
    )
    worker_memory_mb: int | None = Field(
        default=None, gt=0, description="Address-space limit of each worker (RLIMIT_AS)."
    )
    max_body_bytes: int = Field(
        default=MAX_BODY_BYTES, gt=0, description="Request bodies over: 413."
    )
    max_walls: int = Field(default=MAX_WALLS, ge=2)
    max_cubes_per_cell: int = Field(default=MAX_CUBES_PER_CELL, ge=1)
    max_subcubes: int | None = Field(default=None, gt=0, description="Planner's arrangement cap.")
    max_queue: int = Field(default=1000, ge=1, description="Queued jobs over: 429.")
    retry_after: int = Field(default=5, ge=1, description="Retry-After seconds with a 429 or 507.")
    api_token: SecretStr | None = Field(default=None, description="Bearer token, if set.")
    precheck: bool = Field(
        default=True, description="Validate the geometry and postures at POST time (422)."
    )
    progress_interval: float = Field(default=0.2, ge=0, description="Seconds between updates.")
    cancel_grace: float = Field(default=0.5, ge=0, description="SIGTERM to SIGKILL, seconds.")
    shutdown_timeout: float = Field(default=5.0, gt=0)
    page_size: int = Field(default=20, ge=1, le=1000)
    log_level: str = "info"
    log_format: Literal["text", "json"] = Field(
        default="text", description="Log lines as text or one JSON object per line."
    )
    # Disk and retention (sizes take K/M/G suffixes, ages s/m/h/d/w, e.g. "256M", "7d").
    min_free_bytes: int = Field(
        default=256 * 1024 * 1024,
        ge=0,
        description="Below this many free bytes in the data dir: POST /v1/jobs answers 507 and "
        "/healthz says degraded (0 = no floor).",
    )
    retention_max_age: float = Field(
        default=0.0,
        ge=0,
        description="Delete finished jobs this many seconds after they finished (0 = never).",
    )
    retention_max_bytes: int = Field(
        default=0,
        ge=0,
        description="Delete the oldest finished jobs while the job folders hold more (0 = no cap).",
    )
    retention_interval: float = Field(
        default=300.0, gt=0, description="Seconds between two retention sweeps of the server."
    )

    @field_validator("min_free_bytes", "retention_max_bytes", mode="before")
    @classmethod
    def _size(cls, value: object) -> int:
        return parse_size(value)

    @field_validator("retention_max_age", "retention_interval", mode="before")
    @classmethod
    def _age(cls, value: object) -> float:
        return parse_duration(value)

    @field_validator("executor")
    @classmethod
    def _executor_address(cls, value: str) -> str:
        value = value.strip()
        if value == LOCAL_EXECUTOR or _DASK_ADDRESS.match(value):
            return value
        raise ValueError(
            f'must be "local" or a Dask scheduler address like tcp://HOST:8786, got {value!r}'
        )

    @property
    def uses_dask(self) -> bool:
        return self.executor != LOCAL_EXECUTOR

    @property
    def limits(self) -> RequestLimits:
        """The request limits of schemas.limits with these settings' values (the CLI applies
        schemas.limits.DEFAULT_LIMITS, the same values with the default settings)."""
        return RequestLimits(
            max_body_bytes=self.max_body_bytes,
            max_walls=self.max_walls,
            max_cubes_per_cell=self.max_cubes_per_cell,
            max_subcubes=self.max_subcubes,
            time_budget=TIME_BUDGET_SHARE * self.job_timeout,
        )

    @property
    def token(self) -> str | None:
        return self.api_token.get_secret_value() if self.api_token else None
