"""Repositories: the only place that queries the store."""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import and_, case, delete, exists, func, or_, select, true, update
from sqlalchemy.orm import Session

from bodyatlas.store.models import (Analysis, ApiKey, Body, Dataset, IdempotencyRecord, Job, SizeChartRow,
                                    WebhookDelivery, WebhookSubscription, utcnow)

TERMINAL_JOB_STATES = ("SUCCESS", "FAILURE", "REVOKED")
TERMINAL_BODY_STATES = ("SUCCESS", "FAILURE", "CANCELLED")


@dataclass(frozen=True)
class Tenant:
    """Whose rows a request sees: the API key's own, or every row (an admin key, or internal code).

    `key_id` None is a request without a key (an open server: its single tenant), whose rows
    have no owner; rows from before tenancy have none either: they are the admin's.
    """

    key_id: str | None = None
    admin: bool = False

    def owns(self, owner) -> object:
        """SQL: `owner` (a column or expression) is this tenant's."""
        if self.admin:
            return true()
        return owner.is_(None) if self.key_id is None else owner == self.key_id


ADMIN = Tenant(admin=True)  # internal callers (worker, CLI, reaper): no filter


def visible_dataset_ids(tenant: Tenant):
    return select(Dataset.id).where(tenant.owns(Dataset.owner))


def visible_datasets(tenant: Tenant):
    return tenant.owns(Dataset.owner)


def visible_bodies(tenant: Tenant):
    """A body in a dataset is its dataset's owner's; a body without one (a demo body) has its own owner."""
    if tenant.admin:
        return true()
    return or_(Body.dataset_id.in_(visible_dataset_ids(tenant)),
               and_(Body.dataset_id.is_(None), tenant.owns(Body.owner)))


def visible_jobs(tenant: Tenant):
    """A job is its dataset's owner's, or (no dataset: a demo body's job) its body's owner's."""
    if tenant.admin:
        return true()
    own_loose_bodies = select(Body.id).where(Body.dataset_id.is_(None), tenant.owns(Body.owner))
    return or_(Job.dataset_id.in_(visible_dataset_ids(tenant)),
               and_(Job.dataset_id.is_(None), Job.body_id.in_(own_loose_bodies)))


def visible_analyses(tenant: Tenant):
    return true() if tenant.admin else Analysis.dataset_id.in_(visible_dataset_ids(tenant))


def chart_owner():
    """A stored chart's owner: its own, else (optimised by the worker) its dataset's; neither: the admin's."""
    of_dataset = select(Dataset.owner).where(Dataset.id == SizeChartRow.dataset_id).scalar_subquery()
    return case((SizeChartRow.owner.is_not(None), SizeChartRow.owner), else_=of_dataset)


def visible_charts(tenant: Tenant):
    return true() if tenant.admin else tenant.owns(chart_owner())


def dataset_changed_since(since):
    """SQL: the dataset's representation may differ from what it was at `since` (inclusive: a row changed at
    exactly `since` is listed again): it was created then or later, or one of its bodies, jobs or analyses was."""
    return or_(Dataset.created_at >= since,
               exists().where(Body.dataset_id == Dataset.id, Body.updated_at >= since),
               exists().where(Job.dataset_id == Dataset.id, Job.updated_at >= since),
               exists().where(Analysis.dataset_id == Dataset.id,
                              or_(Analysis.created_at >= since, Analysis.finished_at >= since)))


class _Repo:
    model = None
    visible = None  # Tenant -> SQL clause of the rows it sees

    def __init__(self, session: Session):
        self.s = session

    def get(self, id_: str):
        return self.s.get(self.model, id_)

    def get_visible(self, id_: str, tenant: Tenant):
        """The row if `tenant` may see it, else None (as if it did not exist)."""
        if tenant.admin:
            return self.get(id_)
        return self.s.scalars(select(self.model).where(self.model.id == id_, type(self).visible(tenant))).first()

    def create(self, **fields):
        obj = self.model(**fields)
        self.s.add(obj)
        self.s.commit()
        return obj

    def update(self, id_: str, **fields) -> None:
        obj = self.s.get(self.model, id_)
        if obj is None:
            return
        for k, v in fields.items():
            setattr(obj, k, v)
        self.s.commit()

    def _page(self, q, limit: int, offset: int, **equal):
        """One page of `q`'s rows and their total; `column=value` keeps the rows whose column equals a given value."""
        for column, value in equal.items():
            if value:
                q = q.where(getattr(self.model, column) == value)
        total = self.s.scalar(select(func.count()).select_from(q.order_by(None).subquery()))
        return list(self.s.scalars(q.limit(limit).offset(offset))), int(total or 0)


class DatasetRepository(_Repo):
    model = Dataset
    visible = staticmethod(visible_datasets)

    def page(self, limit: int = 50, offset: int = 0, tenant: Tenant = ADMIN, updated_since=None):
        q = select(Dataset).where(visible_datasets(tenant)).order_by(Dataset.created_at.desc(), Dataset.id)
        if updated_since is not None:
            q = q.where(dataset_changed_since(updated_since))
        return self._page(q, limit, offset)

    def find_demo(self) -> Dataset | None:
        return self.s.scalars(select(Dataset).where(Dataset.is_demo.is_(True)).limit(1)).first()

    def body_counts(self, dataset_id: str) -> dict[str, int]:
        rows = self.s.execute(select(Body.state, func.count()).where(Body.dataset_id == dataset_id)
                              .where(Body.source != "representative").group_by(Body.state))
        return {state: int(n) for state, n in rows}

    def delete(self, dataset_id: str) -> None:
        # Explicit deletes: SQLite only cascades with foreign keys on, and jobs hold no FK.
        self.s.execute(delete(Job).where(Job.dataset_id == dataset_id))
        self.s.execute(delete(Analysis).where(Analysis.dataset_id == dataset_id))
        self.s.execute(delete(Body).where(Body.dataset_id == dataset_id))
        self.s.execute(delete(Dataset).where(Dataset.id == dataset_id))
        self.s.commit()


class BodyRepository(_Repo):
    model = Body
    visible = staticmethod(visible_bodies)

    def page(self, dataset_id: str | None = None, state: str | None = None, source: str | None = None,
             limit: int = 100, offset: int = 0, tenant: Tenant = ADMIN, updated_since=None):
        q = select(Body).where(visible_bodies(tenant)).order_by(Body.created_at, Body.id)
        if updated_since is not None:
            q = q.where(Body.updated_at >= updated_since)
        return self._page(q, limit, offset, dataset_id=dataset_id, state=state, source=source)

    def list(self, dataset_id: str | None = None, limit: int = 100, offset: int = 0) -> list[Body]:
        return self.page(dataset_id, limit=limit, offset=offset)[0]

    def of_dataset(self, dataset_id: str, state: str | None = None, population_only: bool = True) -> list[Body]:
        q = select(Body).where(Body.dataset_id == dataset_id).order_by(Body.created_at, Body.id)
        if state:
            q = q.where(Body.state == state)
        if population_only:
            q = q.where(Body.source.in_(("scan", "row", "demo")))
        return list(self.s.scalars(q))

    def n_unfinished(self, dataset_id: str) -> int:
        return int(self.s.scalar(select(func.count()).select_from(Body).where(Body.dataset_id == dataset_id)
                                 .where(Body.state.not_in(TERMINAL_BODY_STATES))) or 0)

    def blob_keys(self, dataset_id: str) -> set[str]:
        """Every blob key (scan, mesh, spectrum) a body of the dataset points at."""
        rows = self.s.execute(select(Body.input_key, Body.mesh_key, Body.spectrum_key)
                              .where(Body.dataset_id == dataset_id))
        return {k for row in rows for k in row if k}

    def referenced(self, keys: set[str]) -> set[str]:
        """The keys among `keys` that some body row still points at (blobs are content-addressed: shared)."""
        if not keys:
            return set()
        found: set[str] = set()
        for col in (Body.input_key, Body.mesh_key, Body.spectrum_key):
            found |= set(self.s.scalars(select(col).where(col.in_(list(keys)))))
        return found

    def delete_representatives(self, dataset_id: str, analysis_id: str) -> None:
        self.s.execute(delete(Body).where(Body.dataset_id == dataset_id, Body.source == "representative",
                                          Body.parent_id == analysis_id))
        self.s.commit()


def erase_unreferenced(s: Session, keys: set[str], blobs) -> int:
    """Erase the blobs among `keys` that no body row points at any more; returns how many.

    Blobs are content-addressed, so two bodies with the same bytes share one: it stays
    while either row exists. What was derived from an erased blob goes with it.
    """
    from bodyatlas.store.derived import DerivedBlobs

    orphans = set(keys) - BodyRepository(s).referenced(set(keys))
    derived = DerivedBlobs(blobs)
    for key in orphans:
        blobs.delete(key)
        derived.erase(key)  # e.g. a body's cached inertia: personal data too
    return len(orphans)


class JobRepository(_Repo):
    model = Job
    visible = staticmethod(visible_jobs)

    def create(self, kind: str, **fields) -> Job:
        return super().create(kind=kind, **fields)

    def page(self, dataset_id: str | None = None, state: str | None = None, kind: str | None = None,
             limit: int = 100, offset: int = 0, tenant: Tenant = ADMIN, updated_since=None):
        q = select(Job).where(visible_jobs(tenant)).order_by(Job.created_at.desc(), Job.id)
        if updated_since is not None:
            q = q.where(Job.updated_at >= updated_since)
        return self._page(q, limit, offset, dataset_id=dataset_id, state=state, kind=kind)

    def list(self, dataset_id: str | None = None, limit: int = 100, offset: int = 0) -> list[Job]:
        return self.page(dataset_id, limit=limit, offset=offset)[0]

    def update(self, job_id: str, **fields) -> None:
        job = self.s.get(Job, job_id)
        if job is None:
            return
        if job.state == "REVOKED" and fields.get("state") not in (None, "REVOKED"):
            fields.pop("state")  # a cancelled job stays cancelled whatever a running task reports
        if fields.get("state") == "STARTED" and job.started_at is None:
            job.started_at = utcnow()
        if fields.get("state") in TERMINAL_JOB_STATES:
            job.finished_at = utcnow()
        job.heartbeat_at = utcnow()
        for k, v in fields.items():
            setattr(job, k, v)
        self.s.commit()

    def add_timing(self, job_id: str, stage: str, seconds: float) -> None:
        job = self.s.get(Job, job_id)
        if job is None:
            return
        job.timings = {**(job.timings or {}), stage: round(float(seconds), 3)}
        self.s.commit()

    def summary(self, dataset_id: str) -> dict[str, int]:
        rows = self.s.execute(select(Job.state, func.count()).where(Job.dataset_id == dataset_id).group_by(Job.state))
        return {state: int(n) for state, n in rows}

    def revoke_dataset(self, dataset_id: str) -> list[Job]:
        jobs = list(self.s.scalars(select(Job).where(Job.dataset_id == dataset_id)
                                   .where(Job.state.not_in(TERMINAL_JOB_STATES))))
        self.s.execute(update(Job).where(Job.id.in_([j.id for j in jobs])).values(state="REVOKED",
                                                                               finished_at=utcnow()))
        self.s.commit()
        return jobs


class AnalysisRepository(_Repo):
    model = Analysis
    visible = staticmethod(visible_analyses)

    def page(self, dataset_id: str, limit: int = 50, offset: int = 0):
        return self._page(select(Analysis).where(Analysis.dataset_id == dataset_id)
                          .order_by(Analysis.created_at.desc()), limit, offset)

    def latest_success(self, dataset_id: str) -> Analysis | None:
        return self.s.scalars(select(Analysis).where(Analysis.dataset_id == dataset_id, Analysis.state == "SUCCESS")
                              .order_by(Analysis.created_at.desc()).limit(1)).first()


class SizeChartRepository(_Repo):
    model = SizeChartRow
    visible = staticmethod(visible_charts)

    def page(self, limit: int = 100, offset: int = 0, tenant: Tenant = ADMIN, updated_since=None):
        q = select(SizeChartRow).where(visible_charts(tenant)).order_by(SizeChartRow.created_at, SizeChartRow.id)
        if updated_since is not None:
            q = q.where(SizeChartRow.updated_at >= updated_since)
        return self._page(q, limit, offset)

    def delete(self, chart_id: str, version: int | None = None) -> bool:
        """Delete the chart (only at `version` when given: a compare-and-delete); False if nothing was."""
        q = delete(SizeChartRow).where(SizeChartRow.id == chart_id)
        if version is not None:
            q = q.where(SizeChartRow.version == version)
        n = self.s.execute(q).rowcount
        self.s.commit()
        return bool(n)

    def update_at_version(self, chart_id: str, expected: int, **fields) -> bool:
        """Update the chart only if it is still at version `expected` (a compare-and-set); False if it is not."""
        n = self.s.execute(update(SizeChartRow).where(SizeChartRow.id == chart_id, SizeChartRow.version == expected)
                           .values(**fields)).rowcount
        self.s.commit()
        return bool(n)


class ApiKeyRepository(_Repo):
    model = ApiKey

    def all(self) -> list[ApiKey]:
        return list(self.s.scalars(select(ApiKey).order_by(ApiKey.created_at)))

    def n_active(self) -> int:
        return int(self.s.scalar(select(func.count()).select_from(ApiKey).where(ApiKey.revoked_at.is_(None))) or 0)


class IdempotencyRepository:
    """Idempotency-Key records: claim a key (insert, atomic on the primary key), finish, forget, expire."""

    def __init__(self, session: Session):
        self.s = session

    def claim(self, scope: str, key: str, expires_at, stale_before) -> tuple[bool, IdempotencyRecord | None]:
        """(True, None) when this request now holds the key; else (False, the record another request made).

        Expired records and running ones started before `stale_before` (their process died) are taken over.
        """
        from sqlalchemy.exc import IntegrityError

        now = utcnow()
        self.s.execute(delete(IdempotencyRecord).where(IdempotencyRecord.expires_at < now))
        self.s.execute(delete(IdempotencyRecord).where(
            IdempotencyRecord.scope == scope, IdempotencyRecord.key == key, IdempotencyRecord.status.is_(None),
            IdempotencyRecord.created_at < stale_before))
        self.s.commit()
        self.s.add(IdempotencyRecord(scope=scope, key=key, created_at=now, expires_at=expires_at))
        try:
            self.s.commit()
            return True, None
        except IntegrityError:
            self.s.rollback()
            return False, self.s.get(IdempotencyRecord, (scope, key))

    def finish(self, scope: str, key: str, fingerprint: str, status: int, headers: list, body: bytes) -> None:
        self.s.execute(update(IdempotencyRecord).where(IdempotencyRecord.scope == scope, IdempotencyRecord.key == key)
                       .values(fingerprint=fingerprint, status=status, headers=headers, body=body))
        self.s.commit()

    def forget(self, scope: str, key: str) -> None:
        self.s.execute(delete(IdempotencyRecord).where(IdempotencyRecord.scope == scope, IdempotencyRecord.key == key))
        self.s.commit()


class WebhookRepository:
    """Webhook subscriptions (a tenant's own) and their deliveries (one per subscription and event)."""

    def __init__(self, session: Session):
        self.s = session

    def create(self, **fields) -> WebhookSubscription:
        sub = WebhookSubscription(**fields)
        self.s.add(sub)
        self.s.commit()
        return sub

    def _mine(self, tenant: Tenant):
        return tenant.owns(WebhookSubscription.owner)

    def page(self, tenant: Tenant, limit: int, offset: int):
        q = select(WebhookSubscription).where(self._mine(tenant)).order_by(WebhookSubscription.created_at)
        total = self.s.scalar(select(func.count()).select_from(q.order_by(None).subquery()))
        return list(self.s.scalars(q.limit(limit).offset(offset))), int(total or 0)

    def get(self, sub_id: str, tenant: Tenant) -> WebhookSubscription | None:
        return self.s.scalars(select(WebhookSubscription).where(WebhookSubscription.id == sub_id,
                                                                 self._mine(tenant))).first()

    def delete(self, sub_id: str) -> None:
        self.s.execute(delete(WebhookDelivery).where(WebhookDelivery.subscription_id == sub_id))
        self.s.execute(delete(WebhookSubscription).where(WebhookSubscription.id == sub_id))
        self.s.commit()

    def subscribed(self, owner: str | None, event: str) -> list[WebhookSubscription]:
        """The subscriptions of `owner` (the rows' API key; None: keyless) to `event`."""
        q = select(WebhookSubscription).where(WebhookSubscription.owner.is_(None) if owner is None
                                              else WebhookSubscription.owner == owner)
        return [sub for sub in self.s.scalars(q) if event in (sub.events or [])]

    def add_delivery(self, sub: WebhookSubscription, event_id: str, event: str, payload: dict) -> str | None:
        """The new delivery's id, or None when this event was already made for this subscription."""
        from sqlalchemy.exc import IntegrityError

        d = WebhookDelivery(subscription_id=sub.id, event_id=event_id, event=event, payload=payload)
        self.s.add(d)
        try:
            self.s.commit()
        except IntegrityError:
            self.s.rollback()
            return None
        return d.id

    def delivery(self, delivery_id: str) -> WebhookDelivery | None:
        return self.s.get(WebhookDelivery, delivery_id)

    def deliveries(self, sub_id: str, limit: int = 50, offset: int = 0):
        q = select(WebhookDelivery).where(WebhookDelivery.subscription_id == sub_id) \
            .order_by(WebhookDelivery.created_at.desc())
        total = self.s.scalar(select(func.count()).select_from(q.order_by(None).subquery()))
        return list(self.s.scalars(q.limit(limit).offset(offset))), int(total or 0)

    def update_delivery(self, delivery_id: str, **fields) -> None:
        self.s.execute(update(WebhookDelivery).where(WebhookDelivery.id == delivery_id).values(**fields))
        self.s.commit()
