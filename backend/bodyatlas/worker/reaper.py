"""The reaper: no job waits forever on a worker that is gone.

A stage is *in flight* while its start is marked in `jobs.deliveries` (see
`tasks.in_flight`). A stage in flight whose job has not reported for longer than the
hard time limit + `reaper_grace_s` cannot still be running (the hard limit would have
ended it): its worker died (kill -9, out of memory, the hard limit) and its message may
be gone (kombu's filesystem transport deletes a message when a worker receives it; a
hard time limit acknowledges it). Such a stage is queued again with the rest of its
chain, until the stage has used up `task_max_deliveries`; then the job and its body end
FAILURE with the reason. Analyses are queued again when their chord cannot fire any
more (every body finished and nothing started them) or, on the embedded broker, when
their wait loop's message was lost. One pass is a few indexed queries; each API process
runs it every `reaper_interval_s` (passes from several processes are harmless: a queued
stage reports at once, which makes it fresh again).
"""

from __future__ import annotations

import logging
import threading
from datetime import timedelta

from sqlalchemy import func, select

from bodyatlas.jobs import STAGES, requeue_analysis, requeue_body_chain
from bodyatlas.settings import Settings, get_settings
from bodyatlas.store.models import Body, Job, utcnow
from bodyatlas.store.repositories import BodyRepository, JobRepository

log = logging.getLogger("bodyatlas.reaper")


def _requeue_body_chain(job: Job, body: Body, stage: str) -> None:
    requeue_body_chain(body.id, job.id, body.source, stage)


def _requeue_analysis(job: Job) -> None:
    requeue_analysis(job.analysis_id, job.id)


def _end(s, job: Job, message: str) -> None:
    JobRepository(s).update(job.id, state="FAILURE", error=message)
    if job.body_id:
        BodyRepository(s).update(job.body_id, state="FAILURE", error=message, claimed_by=None)
    if job.analysis_id:
        from bodyatlas.store.repositories import AnalysisRepository

        AnalysisRepository(s).update(job.analysis_id, state="FAILURE", error=message, finished_at=utcnow())


def reap(settings: Settings | None = None) -> dict[str, list[str]]:
    """One pass; returns the ids of the jobs queued again and of those ended."""
    from bodyatlas.worker.context import store

    settings = settings or get_settings()
    now = utcnow()
    stale = now - timedelta(seconds=settings.stale_after_s)
    quiet = now - timedelta(seconds=settings.reaper_grace_s)
    cap = settings.task_max_deliveries
    out: dict[str, list[str]] = {"requeued": [], "ended": []}
    with store() as s:
        for job in list(s.scalars(select(Job).where(Job.state == "STARTED", Job.heartbeat_at < stale))):
            stage = job.stage or ""
            died = int((job.deliveries or {}).get(stage, 0))
            if died == 0:
                continue  # between stages: its next stage is queued, not running
            if died >= cap:
                _end(s, job, f"{stage}: its worker died {died} times running it (killed, out of memory or past the "
                             f"{settings.resolved_task_time_limit_s} s hard time limit); not started again")
                out["ended"].append(job.id)
                continue
            body = s.get(Body, job.body_id) if job.body_id else None
            try:
                if body is not None and job.kind in ("body_pipeline", "enrich"):
                    _requeue_body_chain(job, body, stage)
                elif job.kind == "analysis" and job.analysis_id:
                    _requeue_analysis(job)
                else:
                    _end(s, job, f"{stage}: its worker stopped (no report for {settings.stale_after_s:.0f} s)")
                    out["ended"].append(job.id)
                    continue
            except Exception as exc:  # noqa: BLE001 - the broker is down: try again on the next pass
                log.warning("reaper: could not queue job %s again (%s)", job.id, exc)
                continue
            JobRepository(s).update(job.id, message=f"{stage}: queued again: its worker stopped reporting "
                                                    f"(attempt {died + 1} of {cap})")
            out["requeued"].append(job.id)
        out["requeued"] += _publish_unpublished(s, settings, quiet)
        out["requeued"] += _reap_analyses(s, settings, quiet)
    if out["requeued"] or out["ended"]:
        log.warning("reaper: queued again %s, ended %s", out["requeued"], out["ended"])
    return out


def _publish_unpublished(s, settings: Settings, quiet) -> list[str]:
    """The outbox: body chains and analyses committed but never handed to the broker (it was down)."""
    done = []
    q = select(Job).where(Job.state == "PENDING", Job.heartbeat_at.is_(None), Job.created_at < quiet,
                          Job.kind.in_(("body_pipeline", "enrich")))
    for job in list(s.scalars(q)):
        body = s.get(Body, job.body_id) if job.body_id else None
        if body is None or body.source not in STAGES:
            continue
        try:
            _requeue_body_chain(job, body, STAGES[body.source][0][0])
        except Exception as exc:  # noqa: BLE001 - still down: the next pass tries again
            log.warning("reaper: the broker is still unreachable (%s)", exc)
            break
        JobRepository(s).update(job.id, message="queued (the task queue was unreachable when it was created)")
        done.append(job.id)
    return done


def _reap_analyses(s, settings: Settings, quiet) -> list[str]:
    """Analyses nothing will start: a chord whose bodies have all finished long ago, a lost wait loop."""
    done = []
    waiting = select(Job).where(Job.kind == "analysis", func.coalesce(Job.heartbeat_at, Job.created_at) < quiet,
                                (Job.state == "PENDING") | ((Job.state == "STARTED") & (Job.stage == "waiting")))
    for job in list(s.scalars(waiting)):
        if job.state == "STARTED" and not settings.embedded:
            continue  # on Redis a wait loop's countdown message stays in the broker until it runs
        if BodyRepository(s).n_unfinished(job.dataset_id):
            continue
        last = s.scalar(select(func.max(Job.finished_at)).where(Job.dataset_id == job.dataset_id,
                                                                Job.kind != "analysis"))
        if last is not None and last > quiet:
            continue  # its bodies just finished: the chord fires now
        try:
            _requeue_analysis(job)
        except Exception as exc:  # noqa: BLE001
            log.warning("reaper: could not queue analysis job %s again (%s)", job.id, exc)
            continue
        JobRepository(s).update(job.id, message="queued again: every body has finished")
        done.append(job.id)
    return done


class Reaper:
    """Runs `reap` every `interval` seconds in a daemon thread until stopped."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self.stop_event = threading.Event()
        self.thread = threading.Thread(target=self._loop, name="bodyatlas-reaper", daemon=True)

    def _loop(self) -> None:
        while not self.stop_event.wait(self.settings.reaper_interval_s):
            try:
                reap(self.settings)
            except Exception as exc:  # noqa: BLE001 - the store may be down for a while: keep trying
                log.warning("reaper: pass failed (%s)", exc)

    def start(self) -> "Reaper":
        self.thread.start()
        return self

    def stop(self) -> None:
        self.stop_event.set()
