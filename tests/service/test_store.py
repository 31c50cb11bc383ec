"""The model store's Alembic migrations on SQLite and on PostgreSQL, and the repositories on both."""

import threading

import pytest
from alembic import command
from alembic.script import ScriptDirectory
from sqlalchemy import inspect

from bodyatlas.store import db
from bodyatlas.store.models import Base

pytestmark = pytest.mark.postgres


@pytest.fixture(params=["sqlite", "postgres"])
def url(request, tmp_path):
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'store.db'}"
    return request.getfixturevalue("postgres_url")


def _head(url):
    return ScriptDirectory.from_config(db.alembic_config(url)).get_current_head()


def test_upgrade_head_creates_the_schema_of_the_models_and_is_repeatable(url):
    db._upgraded.discard(url)
    errors = []

    def go():  # API and workers start together: the lock must serialise them
        try:
            db._upgraded.discard(url)
            db.upgrade(url)
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=go) for _ in range(3)]
    [t.start() for t in threads]
    [t.join() for t in threads]
    assert not errors, errors
    engine = db.get_engine(url)
    insp = inspect(engine)
    tables = set(insp.get_table_names())
    assert set(Base.metadata.tables) <= tables and "alembic_version" in tables
    for name, table in Base.metadata.tables.items():
        assert {c["name"] for c in insp.get_columns(name)} == set(table.columns.keys()), name
    with engine.connect() as c:
        assert c.exec_driver_sql("SELECT version_num FROM alembic_version").scalar() == _head(url)


def test_downgrade_to_base_and_back(url):
    db._upgraded.discard(url)
    db.upgrade(url)
    cfg = db.alembic_config(url)
    command.downgrade(cfg, "base")
    assert "datasets" not in inspect(db.get_engine(url)).get_table_names()
    db._upgraded.discard(url)
    db.upgrade(url)
    assert "datasets" in inspect(db.get_engine(url)).get_table_names()


def test_repositories_page_and_count_on_both_backends(url):
    from bodyatlas.store.repositories import BodyRepository, DatasetRepository, JobRepository

    db._upgraded.discard(url)
    db.upgrade(url)
    s = db.session_factory(url)()
    try:
        ds = DatasetRepository(s).create(name="d", kind="measurements")
        for i in range(7):
            BodyRepository(s).create(dataset_id=ds.id, source="row", state="SUCCESS" if i % 2 else "PENDING")
        JobRepository(s).create("body_pipeline", dataset_id=ds.id)
        items, total = BodyRepository(s).page(ds.id, limit=3, offset=0)
        assert total == 7 and len(items) == 3
        assert DatasetRepository(s).body_counts(ds.id) == {"SUCCESS": 3, "PENDING": 4}
        assert BodyRepository(s).n_unfinished(ds.id) == 4
        assert items[0].created_at.tzinfo is not None  # UTC-aware on SQLite too
        DatasetRepository(s).delete(ds.id)
        assert BodyRepository(s).page(ds.id)[1] == 0 and JobRepository(s).page(ds.id)[1] == 0
    finally:
        s.close()


def test_tenancy_filters_on_both_backends(url):
    """The owner clauses: a key's rows, a dataset-less body's own owner, a worker-made chart its dataset's."""
    from bodyatlas.store.models import SizeChartRow
    from bodyatlas.store.repositories import (ADMIN, AnalysisRepository, BodyRepository, DatasetRepository,
                                              JobRepository, SizeChartRepository, Tenant)

    db._upgraded.discard(url)
    db.upgrade(url)
    s = db.session_factory(url)()
    a, b, keyless = Tenant("ka"), Tenant("kb"), Tenant()
    try:
        ds_a = DatasetRepository(s).create(name="a", kind="measurements", owner="ka")
        ds_old = DatasetRepository(s).create(name="old", kind="measurements")  # no owner: the admin's
        body = BodyRepository(s).create(dataset_id=ds_a.id, source="row", state="SUCCESS")
        loose = BodyRepository(s).create(source="demo", state="SUCCESS", owner="kb")
        job = JobRepository(s).create("body_pipeline", dataset_id=ds_a.id, body_id=body.id)
        loose_job = JobRepository(s).create("generate_demo_body", body_id=loose.id)
        analysis = AnalysisRepository(s).create(dataset_id=ds_a.id, params={})
        optimised = SizeChartRepository(s).create(name="o", spec={}, dataset_id=ds_a.id)  # as the worker stores it
        own_b = SizeChartRepository(s).create(name="b", spec={}, owner="kb")
        s.add(SizeChartRow(name="orphan", spec={}, dataset_id="gone"))
        s.commit()

        def ids(repo, tenant):
            return {x.id for x in repo.page(limit=100, offset=0, tenant=tenant)[0]}

        assert ids(DatasetRepository(s), a) == {ds_a.id} and ids(DatasetRepository(s), b) == set()
        assert ids(DatasetRepository(s), keyless) == {ds_old.id}
        assert ids(DatasetRepository(s), ADMIN) == {ds_a.id, ds_old.id}
        assert ids(BodyRepository(s), a) == {body.id} and ids(BodyRepository(s), b) == {loose.id}
        assert ids(JobRepository(s), a) == {job.id} and ids(JobRepository(s), b) == {loose_job.id}
        assert ids(SizeChartRepository(s), a) == {optimised.id} and ids(SizeChartRepository(s), b) == {own_b.id}
        assert len(ids(SizeChartRepository(s), keyless)) == 1  # the orphan: its dataset is gone, so the admin's
        assert AnalysisRepository(s).get_visible(analysis.id, a) is not None
        assert AnalysisRepository(s).get_visible(analysis.id, b) is None
        assert DatasetRepository(s).get_visible(ds_a.id, b) is None
        assert BodyRepository(s).get_visible(loose.id, ADMIN) is not None
    finally:
        s.close()
