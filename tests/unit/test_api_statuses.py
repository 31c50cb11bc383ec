"""Each operation documents only the statuses it can return: walked from /openapi.json, the rules that
follow from what an operation is (no 404 without an id to look up, 413 only with a body, 410 only where a
stored blob is read), and, on the real app, every documented 401, 403, 404, 413 and 429 provoked."""

import pytest

from .api_client import client as _client
from .api_client import new_key as _key

# A request body each operation accepts (so a 404 is reached, not a 422 from validation first).
CHART = {"name": "c", "unit": "in", "dims": ["chest_girth"],
         "sizes": [{"label": "S", "ranges": {"chest_girth": [30, 34]}}]}
BODIES = {
    ("POST", "/api/v1/datasets"): {"json": {"name": "d", "kind": "measurements"}},
    ("POST", "/api/v1/datasets/{dataset_id}/analyses"): {"json": {}},
    ("POST", "/api/v1/datasets/{dataset_id}/scans"): {"files": {"files": ("a.ply", b"ply")}},
    ("POST", "/api/v1/datasets/{dataset_id}/measurements"): {"content": b"stature\n1750\n",
                                                             "headers": {"content-type": "text/csv"}},
    ("POST", "/api/v1/datasets/{dataset_id}/synthetic"): {"json": {"n": 1}},
    ("POST", "/api/v1/bodies/demo"): {"json": {}},
    ("POST", "/api/v1/bodies/{body_id}/enrich"): {"json": {"deltas": {"waist_girth": 10}}},
    ("POST", "/api/v1/size-charts"): {"json": CHART},
    ("POST", "/api/v1/size-charts/csv"): {"content": b"dim,S\nchest (min),30\nchest (max),34\n",
                                          "headers": {"content-type": "text/csv"}},
    ("PUT", "/api/v1/size-charts/{chart_id}"): {"json": CHART},
    ("POST", "/api/v1/size-charts/{chart_id}/evaluate"): {"json": {"dataset_id": "0" * 32}},
    ("POST", "/api/v1/size-charts/optimize"): {"json": {"dataset_id": "0" * 32, "dims": ["chest_girth"],
                                                        "width": [40]}},
    ("POST", "/api/v1/size-charts/curve"): {"json": {"dataset_id": "0" * 32, "dims": ["chest_girth"], "width": [4]}},
    ("GET", "/api/v1/size-charts/{chart_id}/grading"): {"params": {"dataset_id": "0" * 32}},
    ("GET", "/api/v1/size-charts/{chart_id}/grading.csv"): {"params": {"dataset_id": "0" * 32}},
    ("POST", "/api/v1/size-charts/{chart_id}/recommend"): {"json": {"measurements": {"chest_girth": 32},
                                                                    "unit": "in"}},
    ("POST", "/api/v1/fit-models"): {"json": {"chart_id": "brand-b", "dataset_id": "0" * 32}},
}
LOOKS_UP_AN_ID_IN_ITS_BODY = {("POST", "/api/v1/size-charts/optimize"),  # dataset_id
                              ("POST", "/api/v1/size-charts/curve"),
                              ("POST", "/api/v1/fit-models")}  # chart_id, dataset_id
READS_BLOBS = ("/mesh.", "/spectrum", "/inertia", "/measurement-loops")
OPEN = ("/api/v1/health", "/api/v1/health/ready", "/api/v1/problems", "/api/v1/problems/{code}")


def _operations(app):
    doc = _client(app).get("/openapi.json").json()
    return [(m.upper(), path, op) for path, ops in doc["paths"].items() for m, op in ops.items()]


def _url(path):  # made-up ids: no such dataset, body, job, analysis or chart; `nope` is no mesh format
    return (path.replace("{fmt}", "nope" if path.startswith("/api/v1/template") else "ply")
            .replace("{dataset_id}", "0" * 32).replace("{body_id}", "0" * 32).replace("{job_id}", "0" * 32)
            .replace("{analysis_id}", "0" * 32).replace("{chart_id}", "0" * 32).replace("{code}", "nope").replace("{label}", "M"))


def _send(client, method, path, **extra):
    return client.request(method, _url(path), **{**BODIES.get((method, path), {}), **extra})


def test_every_documented_status_follows_from_what_the_operation_does(app_with):
    ops = _operations(app_with())
    assert len(ops) >= 38
    for method, path, op in ops:
        codes = {int(c) for c in op["responses"]}
        has_body = "requestBody" in op
        params = op.get("parameters", [])
        takes_input = has_body or any(p["in"] != "path" or p["schema"].get("type") != "string" for p in params)
        where = f"{method} {path}: {sorted(codes)}"
        assert codes <= {200, 201, 202, 204, 304, 400, 401, 403, 404, 409, 410, 412, 413, 422, 429, 503, 504}, where
        assert {400, 429, 504} <= codes, where  # the middleware answers every operation
        if "{" not in path and (method, path) not in LOOKS_UP_AN_ID_IN_ITS_BODY:
            assert 404 not in codes, where  # nothing to look up: a list or a create never answers 404
        assert (413 in codes) == has_body, where
        assert ({401, 403} <= codes) == (path not in OPEN), where  # keyed: all but the health checks and problems
        if 410 in codes:
            assert any(p in path for p in READS_BLOBS), where
        if 422 in codes:
            assert takes_input, where  # a bare string id cannot fail validation
        if 503 in codes:
            # only what queues work, and the readiness probe (503: the store or broker does not answer)
            assert method == "POST" or path == "/api/v1/health/ready", where
        if 304 in codes:
            assert method == "GET" and "ETag" in str(op), where  # only a conditional GET of an ETag'd resource
        if 412 in codes:
            assert method in ("PUT", "DELETE") and "If-Match" in op.get("description", ""), where
        for c in codes - {200, 201, 202, 204, 304}:
            content = op["responses"][str(c)]["content"]
            assert set(content) == {"application/problem+json"}, where  # errors are RFC 9457 problems
            model = "ValidationErrorOut" if c == 422 else "ErrorOut"  # a problem, with pydantic's `errors` on 422
            assert content["application/problem+json"]["schema"] == {"$ref": f"#/components/schemas/{model}"}, where
    listed = {(m, p): {int(c) for c in op["responses"]} for m, p, op in ops}
    for path in ("/api/v1/datasets", "/api/v1/bodies", "/api/v1/jobs", "/api/v1/size-charts"):
        assert 404 not in listed[("GET", path)], path


def test_every_documented_401_403_404_413_and_429_is_answered(app_with):
    keyed = app_with(write_requires_key="true", read_requires_key="true", rate_limit="off", max_upload_mb="1")
    ops = _operations(keyed)
    token = _key("k")
    anonymous, with_key = _client(keyed), _client(keyed, token)
    for method, path, op in ops:
        codes = {int(c) for c in op["responses"]}
        if 401 in codes:
            r = _send(anonymous, method, path)
            assert r.status_code == 401, (method, path)
            assert r.headers["content-type"] == "application/problem+json", (method, path)
            assert r.json()["code"] == "api_key_required" and r.json()["status"] == 401, (method, path, r.text)
        else:
            assert _send(anonymous, method, path).status_code != 401, (method, path)
        if 404 in codes:
            r = _send(with_key, method, path)
            assert r.status_code == 404, (method, path, r.status_code, r.text)
            assert r.json()["code"] == "not_found" and r.json()["instance"] == _url(path), (method, path, r.text)
        if 413 in codes:
            big = {"content": b"x" * 2_100_000, "headers": {"content-type": "application/octet-stream"}}
            r = _send(with_key, method, path, **big)
            assert r.status_code == 413 and r.json()["code"] == "payload_too_large", (method, path)

    open_app = app_with(write_requires_key="false", read_requires_key="false", rate_limit="off")
    remote = _client(open_app, host="192.168.1.20")
    for method, path, op in _operations(open_app):
        if 403 in {int(c) for c in op["responses"]}:
            assert _send(remote, method, path).status_code == 403, (method, path)

    limited = app_with(write_requires_key="true", read_requires_key="true", rate_limit="1/minute",
                       rate_limit_storage="memory://")
    client = _client(limited, _key("limited"))
    client.get("/api/v1/health")  # the key's one request this minute
    for method, path, op in _operations(limited):
        assert 429 in {int(c) for c in op["responses"]}
        r = _send(client, method, path)
        assert r.status_code == 429 and r.headers["retry-after"], (method, path, r.status_code)
        assert r.headers["content-type"] == "application/problem+json" and r.json()["code"] == "rate_limited"


def test_every_documented_400_and_504_is_answered_with_its_json_error(app_with):
    """The middleware's statuses, provoked on every operation: a Host header the server does not serve
    (400), a malformed Content-Length (400), and a request over the request timeout (504), each a JSON
    error with a sentence, as documented."""
    app = app_with(rate_limit="off")
    client = _client(app)
    ops = _operations(app)
    for method, path, op in ops:
        assert {400, 504} <= {int(c) for c in op["responses"]}, (method, path)
        r = _send(client, method, path, headers={"host": "evil.example"})
        assert r.status_code == 400 and r.headers["content-type"] == "application/problem+json", \
            (method, path, r.status_code, r.headers.get("content-type"), r.text[:200])
        assert r.json()["code"] == "host_not_allowed" and "host" in r.json()["detail"].lower(), (method, path, r.text)
        r = _send(client, method, path, headers={"content-length": "ten"})
        assert r.status_code == 400 and "Content-Length" in r.json()["detail"], (method, path, r.status_code, r.text)

    # A 1 us timeout fires at the first await of any route that awaits (a sync route's thread, a body
    # read); an async route that answers without awaiting has started (and sent) its answer first: its
    # answer must then be whole (the timeout never cuts a started answer), never a 504 after a 404's head.
    slow = app_with(rate_limit="off", request_timeout_s="0.000001")
    client = _client(slow)
    timed_out = []
    for method, path, _ in ops:  # the same routes
        r = _send(client, method, path)
        if r.status_code == 504:
            assert r.json()["code"] == "request_timeout" and "longer than" in r.json()["detail"], (method, path, r.text)
            timed_out.append((method, path))
        else:
            assert int(r.headers["content-length"]) == len(r.content) > 0, (method, path, r.status_code)
    assert len(timed_out) >= 0.8 * len(ops), f"only {len(timed_out)} of {len(ops)} operations answered 504"
