"""SQLAlchemy 2 models of the model store.

The schema is owned by the Alembic migrations in `store/migrations/` (app and worker
start-up run `upgrade head`); these classes must stay in step with them.
"""

from __future__ import annotations

import uuid
from datetime import datetime, timezone

from sqlalchemy import JSON, Boolean, Float, ForeignKey, Integer, LargeBinary, String, Text, UniqueConstraint
from sqlalchemy import DateTime as _DateTime
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column
from sqlalchemy.types import TypeDecorator


def new_id() -> str:
    return uuid.uuid4().hex


def utcnow() -> datetime:
    return datetime.now(timezone.utc)


class UTCDateTime(TypeDecorator):
    """Timezone-aware UTC datetimes on every backend (SQLite hands back naive ones, and stores an aware one's
    wall-clock digits without its offset: a bound value is converted to UTC first, so comparisons hold)."""

    impl = _DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value, dialect):
        if value is not None and value.tzinfo is None:
            value = value.replace(tzinfo=timezone.utc)
        return value.astimezone(timezone.utc) if value is not None else None

    def process_result_value(self, value, dialect):
        if value is not None and value.tzinfo is None:
            value = value.replace(tzinfo=timezone.utc)
        return value


def DateTime(timezone: bool = True):  # noqa: N802 - reads like the SQLAlchemy type it stands for
    return UTCDateTime()


class Base(DeclarativeBase):
    pass


class Dataset(Base):
    __tablename__ = "datasets"
    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    name: Mapped[str] = mapped_column(String(200))
    kind: Mapped[str] = mapped_column(String(20))  # scans | measurements | synthetic
    description: Mapped[str | None] = mapped_column(Text, nullable=True)
    spectrum_operator: Mapped[str] = mapped_column(String(10), default="mds")
    spectrum_k: Mapped[int] = mapped_column(Integer, default=300)
    is_demo: Mapped[bool] = mapped_column(Boolean, default=False)
    meta: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    # the API key that created it; None: created without a key (or before tenancy), the admin's
    owner: Mapped[str | None] = mapped_column(String(16), nullable=True, index=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Body(Base):
    __tablename__ = "bodies"
    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    dataset_id: Mapped[str | None] = mapped_column(ForeignKey("datasets.id", ondelete="CASCADE"), index=True,
                                                   nullable=True)
    source: Mapped[str] = mapped_column(String(20), default="demo")  # demo | scan | row | enriched | representative
    name: Mapped[str | None] = mapped_column(String(300), nullable=True)  # file name or row id
    gender: Mapped[str | None] = mapped_column(String(10), nullable=True)
    state: Mapped[str] = mapped_column(String(20), default="PENDING", index=True)  # PENDING|RUNNING|SUCCESS|FAILURE|CANCELLED
    stage: Mapped[str | None] = mapped_column(String(20), nullable=True)  # fit | synthesise | measure | spectrum | done
    job_id: Mapped[str | None] = mapped_column(String(32), nullable=True, index=True)
    parent_id: Mapped[str | None] = mapped_column(String(32), nullable=True)  # enriched: the body it came from
    mesh_key: Mapped[str | None] = mapped_column(String(64), nullable=True)  # PLY blob in template topology
    input_key: Mapped[str | None] = mapped_column(String(64), nullable=True)  # uploaded scan blob
    input_format: Mapped[str | None] = mapped_column(String(10), nullable=True)
    spectrum_key: Mapped[str | None] = mapped_column(String(64), nullable=True)  # JSON blob of the spectrum
    measurements: Mapped[dict | None] = mapped_column(JSON, nullable=True)  # canonical name -> mm
    target: Mapped[dict | None] = mapped_column(JSON, nullable=True)  # row / enrichment targets, mm
    params: Mapped[dict | None] = mapped_column(JSON, nullable=True)  # body-model parameters
    report: Mapped[dict | None] = mapped_column(JSON, nullable=True)  # fit report
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    # Set when a batch task claims this body's stage (synthesis runs rows in batches).
    claimed_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    claimed_by: Mapped[str | None] = mapped_column(String(64), nullable=True)
    owner: Mapped[str | None] = mapped_column(String(16), nullable=True)  # bodies without a dataset only
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    # every change of the row (an ORM flush or a Core UPDATE): what `updated_since` compares
    updated_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), default=utcnow, onupdate=utcnow,
                                                        nullable=True, index=True)


class Job(Base):
    __tablename__ = "jobs"
    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    kind: Mapped[str] = mapped_column(String(40))
    state: Mapped[str] = mapped_column(String(20), default="PENDING", index=True)  # PENDING|STARTED|SUCCESS|FAILURE|REVOKED
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    stage: Mapped[str | None] = mapped_column(String(20), nullable=True)
    message: Mapped[str | None] = mapped_column(Text, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    body_id: Mapped[str | None] = mapped_column(String(32), index=True, nullable=True)
    dataset_id: Mapped[str | None] = mapped_column(String(32), index=True, nullable=True)
    analysis_id: Mapped[str | None] = mapped_column(String(32), nullable=True)
    chart_id: Mapped[str | None] = mapped_column(String(64), nullable=True)
    task_ids: Mapped[list | None] = mapped_column(JSON, nullable=True)  # Celery task ids (for cancel)
    timings: Mapped[dict | None] = mapped_column(JSON, nullable=True)  # stage -> seconds
    result: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)  # last report
    updated_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), default=utcnow, onupdate=utcnow,
                                                        nullable=True, index=True)  # every change: `updated_since`
    # stage -> starts without an orderly exit (the worker died in them); 0 once the stage has ended
    deliveries: Mapped[dict | None] = mapped_column(JSON, nullable=True)


class Analysis(Base):
    __tablename__ = "analyses"
    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    dataset_id: Mapped[str] = mapped_column(ForeignKey("datasets.id", ondelete="CASCADE"), index=True)
    state: Mapped[str] = mapped_column(String(20), default="PENDING")
    params: Mapped[dict] = mapped_column(JSON)
    job_id: Mapped[str | None] = mapped_column(String(32), nullable=True)
    result: Mapped[dict | None] = mapped_column(JSON, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class SizeChartRow(Base):
    __tablename__ = "size_charts"
    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    name: Mapped[str] = mapped_column(String(200))
    spec: Mapped[dict] = mapped_column(JSON)  # the chart JSON of the design contract
    dataset_id: Mapped[str | None] = mapped_column(String(32), nullable=True)  # optimised from
    version: Mapped[int] = mapped_column(Integer, default=1)
    owner: Mapped[str | None] = mapped_column(String(16), nullable=True)  # None: its dataset's owner, else the admin's
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class ApiKey(Base):
    __tablename__ = "api_keys"
    id: Mapped[str] = mapped_column(String(16), primary_key=True)  # public prefix of the token
    name: Mapped[str] = mapped_column(String(200))
    key_hash: Mapped[str] = mapped_column(String(64))  # sha256 hex of the whole token
    admin: Mapped[bool] = mapped_column(Boolean, default=False)  # sees and deletes every tenant's data
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    last_used_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class IdempotencyRecord(Base):
    """The first answer to a POST with an `Idempotency-Key`, replayed to its repeats until `expires_at`.

    Scoped per API key (`scope`: the key id, "" for keyless requests). `status` None: the
    first request is still running. `fingerprint`: sha256 of method, path, query and body.
    """

    __tablename__ = "idempotency_keys"
    scope: Mapped[str] = mapped_column(String(16), primary_key=True)
    key: Mapped[str] = mapped_column(String(255), primary_key=True)
    fingerprint: Mapped[str | None] = mapped_column(String(64), nullable=True)
    status: Mapped[int | None] = mapped_column(Integer, nullable=True)
    headers: Mapped[list | None] = mapped_column(JSON, nullable=True)  # [[name, value], ...] of the answer
    body: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), index=True)


class WebhookSubscription(Base):
    """A URL an API key registered for completion events, with the secret its deliveries are signed with."""

    __tablename__ = "webhook_subscriptions"
    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    owner: Mapped[str | None] = mapped_column(String(16), nullable=True, index=True)  # the API key; None: keyless
    url: Mapped[str] = mapped_column(String(2000))
    events: Mapped[list] = mapped_column(JSON)  # event types: job.completed, dataset.completed
    secret: Mapped[str] = mapped_column(String(100))  # HMAC-SHA256 key (kept: every delivery is signed with it)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class WebhookDelivery(Base):
    """One event for one subscription: its payload (sent byte for byte on every attempt) and how it went."""

    __tablename__ = "webhook_deliveries"
    id: Mapped[str] = mapped_column(String(32), primary_key=True, default=new_id)
    subscription_id: Mapped[str] = mapped_column(ForeignKey("webhook_subscriptions.id", ondelete="CASCADE"),
                                                 index=True)
    event_id: Mapped[str] = mapped_column(String(120))  # unique per subscription: an event is delivered once
    event: Mapped[str] = mapped_column(String(40))
    payload: Mapped[dict] = mapped_column(JSON)
    state: Mapped[str] = mapped_column(String(20), default="PENDING")  # PENDING | DELIVERED | FAILED
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    last_status: Mapped[int | None] = mapped_column(Integer, nullable=True)
    last_error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    delivered_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    __table_args__ = (UniqueConstraint("subscription_id", "event_id", name="uq_webhook_delivery_event"),)
