"""Webhooks end to end: the real API and Celery worker on Redis, a receiver HTTP server in this process.

A key registers a URL; the worker POSTs `job.completed` and `dataset.completed` when a synthetic
dataset's body finishes, signed with HMAC-SHA256 of the body under the subscription's secret; the
receiver refuses the first attempt (500) and the delivery is retried with backoff until it is taken.
Another key's subscription hears nothing of it.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from .conftest import Services, _flush_redis, create_key, free_port, service_env

pytestmark = pytest.mark.service


class Receiver:
    """Records every POST (path, headers, raw body, time); answers 500 to the first `fail_first` per path."""

    def __init__(self, fail_first: int = 1):
        self.port = free_port()
        self.received: list[dict] = []
        self.fail_first = fail_first
        self.lock = threading.Lock()
        receiver = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):  # noqa: N802 - the http.server name
                body = self.rfile.read(int(self.headers.get("Content-Length") or 0))
                with receiver.lock:
                    seen = sum(1 for r in receiver.received if r["path"] == self.path)
                    receiver.received.append({"path": self.path, "body": body,
                                              "headers": {k.lower(): v for k, v in self.headers.items()},
                                              "at": time.time()})
                self.send_response(500 if seen < receiver.fail_first else 204)
                self.end_headers()

            def log_message(self, *_a):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", self.port), Handler)
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.port}{path}"

    def stop(self):
        self.server.shutdown()


def _key(env, name):
    return create_key(env, name)["token"]


@pytest.fixture(scope="module")
def hooked(redis_url, tmp_path_factory):
    data = tmp_path_factory.mktemp("webhooks")
    _flush_redis()
    env = service_env(data, None, BODYATLAS_WRITE_REQUIRES_KEY="1", BODYATLAS_READ_REQUIRES_KEY="1",
                      BODYATLAS_WEBHOOK_RETRY_BASE_S="1", BODYATLAS_WEBHOOK_MAX_ATTEMPTS="4",
                      BODYATLAS_WEBHOOK_ALLOWED_NETWORKS='["127.0.0.1/32"]')  # the receiver is on loopback
    svc = Services(env, data)
    svc.start_api()
    svc.start_worker(concurrency=1)
    receiver = Receiver(fail_first=1)
    yield svc, receiver, _key(env, "plm"), _key(env, "other")
    receiver.stop()
    svc.stop()


def _wait(cond, timeout, what):
    deadline = time.time() + timeout
    while time.time() < deadline:
        out = cond()
        if out:
            return out
        time.sleep(0.5)
    raise AssertionError(f"timed out waiting for {what}")


def test_completion_events_arrive_signed_and_are_retried(hooked):
    svc, receiver, token, other = hooked
    auth, other_auth = {"X-API-Key": token}, {"X-API-Key": other}
    status, bad = svc.call("POST", "/webhooks", body={"url": "ftp://x.example/hook"}, headers=auth)
    assert status == 422 and bad["code"] == "invalid_input"
    hook = svc.ok("POST", "/webhooks", 201, body={"url": receiver.url("/plm")}, headers=auth)
    secret = hook["secret"]
    assert secret.startswith("whsec_") and set(hook["events"]) == {"job.completed", "dataset.completed"}
    listed = svc.ok("GET", "/webhooks", headers=auth)
    assert listed["total"] == 1 and "secret" not in listed["items"][0]  # the secret is shown once
    svc.ok("POST", "/webhooks", 201, body={"url": receiver.url("/other")}, headers=other_auth)
    assert svc.call("GET", f"/webhooks/{hook['id']}", headers=other_auth)[0] == 404  # another key's

    ds = svc.ok("POST", "/datasets", 201, body={"name": "hooked", "kind": "synthetic"}, headers=auth)
    queued = svc.ok("POST", f"/datasets/{ds['id']}/synthetic", 202, body={"n": 1, "seed": 3}, headers=auth)
    job_id = queued["job_ids"][0]

    def delivered():
        ok = [r for r in receiver.received if r["path"] == "/plm"]
        events = {json.loads(r["body"])["type"] for r in ok[1:]}  # the first attempt was refused
        return ok if {"job.completed", "dataset.completed"} <= events else None

    got = _wait(delivered, 600, "both events at /plm")
    for r in got:
        body, headers = r["body"], r["headers"]
        expected = "sha256=" + hmac.new(secret.encode(), body, hashlib.sha256).hexdigest()
        assert hmac.compare_digest(headers["x-bodyatlas-signature"], expected), headers
        event = json.loads(body)
        assert headers["x-bodyatlas-event"] == event["type"] and headers["content-type"] == "application/json"
    by_type = {}
    for r in got:
        by_type.setdefault(json.loads(r["body"])["type"], []).append(r)
    job_event = json.loads(by_type["job.completed"][-1]["body"])
    assert job_event["data"]["job"]["id"] == job_id and job_event["data"]["job"]["state"] == "SUCCESS"
    assert job_event["data"]["links"]["job"] == f"/api/v1/jobs/{job_id}"
    ds_event = json.loads(by_type["dataset.completed"][-1]["body"])
    assert ds_event["data"]["dataset"] == {"id": ds["id"], "n_bodies": 1, "bodies": {"SUCCESS": 1}}
    # the refused first attempt was retried: the same delivery, byte for byte, after the backoff (>= 1 s)
    first = got[0]
    first_id = first["headers"]["x-bodyatlas-delivery"]
    retries = [r for r in got[1:] if r["headers"]["x-bodyatlas-delivery"] == first_id]
    assert retries and retries[0]["body"] == first["body"] and retries[0]["at"] - first["at"] >= 0.9
    # each event once (the retry aside), and recorded as delivered with its attempts
    assert sum(1 for r in got if r["headers"]["x-bodyatlas-delivery"] != first_id) == 1
    deliveries = _wait(lambda: (lambda d: d if all(x["state"] == "DELIVERED" for x in d["items"]) and d["total"] == 2
                                else None)(svc.ok("GET", f"/webhooks/{hook['id']}/deliveries", headers=auth)),
                       30, "deliveries recorded")
    assert sorted(d["attempts"] for d in deliveries["items"]) == [1, 2], deliveries
    assert not [r for r in receiver.received if r["path"] == "/other"]  # the other key heard nothing

    svc.ok("DELETE", f"/webhooks/{hook['id']}", 204, headers=auth)
    assert svc.call("GET", f"/webhooks/{hook['id']}", headers=auth)[0] == 404
