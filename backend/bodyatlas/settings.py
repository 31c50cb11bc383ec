"""Settings, from the environment (prefix BODYATLAS_) in one place.

The embedded default needs no external service: SQLite for the store, kombu's
filesystem transport as the Celery broker, SQLite for Celery results and a local
folder for blobs, all under `BODYATLAS_DATA_DIR` (default `./var`). Production sets
`BODYATLAS_DATABASE_URL` (PostgreSQL), `BODYATLAS_BROKER_URL` and
`BODYATLAS_RESULT_BACKEND` (Redis) and `BODYATLAS_BLOB_DIR` (a volume).
"""

from __future__ import annotations

import functools
import ipaddress
from typing import Literal
from pathlib import Path

from pydantic import field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="BODYATLAS_", extra="ignore")

    data_dir: Path = Path("var")
    database_url: str | None = None
    # A file holding the database password (a Docker secret): it replaces the URL's password, so none is inline.
    database_password_file: Path | None = None
    broker_url: str | None = None
    result_backend: str | None = None
    blob_dir: Path | None = None
    frontend_dir: Path | None = None  # built frontend (frontend/dist); found next to the repo if unset
    cors_origins: list[str] = []
    read_requires_key: bool = False
    write_requires_key: bool = False  # the embedded default is local and open; production turns it on
    max_upload_mb: int = 200
    max_upload_files: int = 100  # scan and landmark files in one upload, zip members included
    max_upload_total_mb: int = 1000  # bytes of one upload once its zips are unpacked
    max_vertices: int = 1_000_000  # checked from the header / a streaming count before a scan is parsed
    max_text_mesh_mb: float = 16.0  # ASCII PLY/STL, OBJ, glTF: parsing costs 11-54x the size in memory
    max_rows: int = 100_000
    # Per verified API key (or client address), in the `limits` library's notation; "0" = off.
    rate_limit: str = "600/minute;120/10 seconds"
    rate_limit_storage: str = "memory://"  # "redis://host:6379/2": one limit shared by every API process
    rate_limit_loopback: bool = False  # also limit loopback clients without a key (the local user)
    # Host header names answered (DNS rebinding); loopback names are always in. ["*"] = any.
    allowed_hosts: list[str] = []
    # Requests that need no key are answered only on loopback unless this says the server is public.
    allow_open_remote: bool = False
    webhook_max_attempts: int = 8  # a webhook delivery is tried this many times in all, then FAILED
    webhook_retry_base_s: float = 10.0  # the first retry's delay; then x2 each time, at most an hour
    webhook_timeout_s: float = 10.0  # a receiver that has not answered by then counts as a failed attempt
    # Deliveries go only to public addresses; these CIDRs are opened too (an intranet PLM: ["10.20.0.0/16"]).
    webhook_allowed_networks: list[str] = []
    idempotency_ttl_s: int = 86_400  # how long a POST's Idempotency-Key replays its first answer
    request_timeout_s: float = 300.0  # answer 504 when a request has not started answering by then; 0 = off
    worker_concurrency: int | None = None  # worker processes; default: one per core (at most 2) embedded, else 1
    # Reads of bodies/datasets need a key only when this is on; writes need one when
    # `write_requires_key` is on (production). Keys: `bodyatlas keys create`.
    visibility_timeout: int = 3600  # Redis: seconds before an unacknowledged task (dead worker) is redelivered
    task_max_retries: int = 3  # transient failures (OSError, DB operational errors) are retried this often
    # Every task ends: a soft limit raises inside it (the job ends FAILURE with the reason), the
    # hard limit kills its process. A stage whose worker died (kill -9, out of memory, the hard
    # limit) is started again at most `task_max_deliveries` times in all, then the job ends FAILURE.
    task_soft_time_limit_s: int = 1800
    task_time_limit_s: int | None = None  # hard limit; default: the soft limit + 60 s
    task_max_deliveries: int = 3
    # Memory of each worker process (one task at a time): RLIMIT_DATA, so an allocation past it fails
    # inside the task (the job ends FAILURE) and the process lives on; 0 = off. A synthesis needs < 1 GB.
    task_max_memory_mb: int = 8192
    # The reaper (a thread of each API process) re-queues a stage in flight for longer than the
    # hard limit + `reaper_grace_s` (its worker is gone) and ends jobs that used up their deliveries.
    reaper_interval_s: float = 60.0  # 0 = off
    reaper_grace_s: float = 120.0
    analysis_wait_s: float = 86_400.0  # an analysis waits this long for its dataset's unfinished bodies, then FAILURE
    synth_batch: int = 25  # rows synthesised together by one task (the optimiser is batched)
    spectrum_operator: str = "mds"  # default operator and number of eigenvalues of a new dataset
    spectrum_k: int = 300
    # First-start demo: on the embedded default, a demo population is synthesised and
    # analysed in the background the first time the store is empty. None = on when embedded.
    demo_on_start: bool | None = None
    demo_n: int = 240
    demo_seed: int = 2026
    demo_spectrum_k: int = 50
    # Log lines: "text" (local runs) or "json" (one object a line; the Docker image and compose).
    log_format: Literal["text", "json"] = "text"
    ready_timeout_s: float = 2.0  # each check of /api/v1/health/ready (store, broker) answers within this

    @property
    def resolved_allowed_hosts(self) -> list[str]:
        return ["*"] if "*" in self.allowed_hosts else ["localhost", "127.0.0.1", "::1", *self.allowed_hosts]

    @field_validator("webhook_allowed_networks")
    @classmethod
    def _networks_parse(cls, cidrs: list[str]) -> list[str]:
        for cidr in cidrs:
            try:
                ipaddress.ip_network(cidr.strip(), strict=False)
            except ValueError as exc:
                raise ValueError(f"BODYATLAS_WEBHOOK_ALLOWED_NETWORKS holds a bad network: {exc}") from None
        return cidrs

    @model_validator(mode="after")
    def _soft_within_hard(self) -> "Settings":
        if self.task_time_limit_s is not None and self.task_time_limit_s < self.task_soft_time_limit_s:
            raise ValueError(f"BODYATLAS_TASK_TIME_LIMIT_S ({self.task_time_limit_s}) must not be below "
                             f"BODYATLAS_TASK_SOFT_TIME_LIMIT_S ({self.task_soft_time_limit_s})")
        return self

    @property
    def resolved_task_time_limit_s(self) -> int:
        return self.task_time_limit_s or self.task_soft_time_limit_s + 60

    @property
    def stale_after_s(self) -> float:
        """A stage in flight this long without a report has lost its worker (the hard limit would have ended it)."""
        return self.resolved_task_time_limit_s + self.reaper_grace_s

    @functools.cached_property
    def resolved_database_url(self) -> str:
        url = self.database_url or f"sqlite:///{(self.data_dir / 'bodyatlas.db').resolve()}"
        if self.database_password_file is None:
            return url
        from sqlalchemy.engine import make_url

        try:
            password = self.database_password_file.read_text(encoding="utf-8").strip()
        except OSError as exc:
            raise ValueError(f"BODYATLAS_DATABASE_PASSWORD_FILE cannot be read ({exc.strerror})") from None
        return make_url(url).set(password=password).render_as_string(hide_password=False)

    @property
    def resolved_blob_dir(self) -> Path:
        return (self.blob_dir or self.data_dir / "blobs").resolve()

    @property
    def broker_folder(self) -> Path:
        return (self.data_dir / "broker").resolve()

    @property
    def resolved_broker_url(self) -> str:
        return self.broker_url or "filesystem://"

    @property
    def resolved_result_backend(self) -> str:
        return self.result_backend or f"db+sqlite:///{(self.data_dir / 'celery-results.db').resolve()}"

    @property
    def embedded(self) -> bool:
        """True when running on the embedded default broker (no external services)."""
        return self.resolved_broker_url.startswith("filesystem://")

    @property
    def resolved_worker_concurrency(self) -> int:
        if self.worker_concurrency:
            return self.worker_concurrency
        import os

        return max(1, min(2, os.cpu_count() or 1)) if self.embedded else 1

    @property
    def resolved_demo_on_start(self) -> bool:
        return self.embedded if self.demo_on_start is None else self.demo_on_start

    @property
    def resolved_frontend_dir(self) -> Path | None:
        if self.frontend_dir:
            return self.frontend_dir
        candidate = Path(__file__).resolve().parents[2] / "frontend" / "dist"
        return candidate if candidate.exists() else None


@functools.lru_cache(maxsize=1)
def get_settings() -> Settings:
    s = Settings()
    s.data_dir.mkdir(parents=True, exist_ok=True)
    return s
