"""Tenancy on the real server and worker: two keys from `bodyatlas keys create`, each sees only its own
dataset and the bodies, meshes and jobs the worker made in it (another's answer 404, as a missing one
does); an admin key sees both and deletes either."""

import time

import pytest

from .conftest import Services, _flush_redis, create_key, service_env

ROWS = b"id,gender,stature,chest_girth,waist_girth,unit\na,male,1750,980,850,mm\n"


def _key(env, name, *flags):
    return {"X-API-Key": create_key(env, name, *flags)["token"]}


@pytest.fixture(scope="module")
def keyed_services(redis_url, tmp_path_factory):
    data = tmp_path_factory.mktemp("tenancy-data")
    _flush_redis()
    svc = Services(service_env(data, None, BODYATLAS_WRITE_REQUIRES_KEY="1", BODYATLAS_READ_REQUIRES_KEY="1",
                               BODYATLAS_RATE_LIMIT="off"), data)
    svc.start_api()
    svc.start_worker(concurrency=1)
    yield svc
    svc.stop()


def test_two_keys_see_only_their_own_finished_bodies_and_the_admin_sees_both(keyed_services):
    svc = keyed_services
    a, b, root = _key(svc.env, "a"), _key(svc.env, "b"), _key(svc.env, "root", "--admin")
    made = {}
    for name, key in (("a", a), ("b", b)):
        ds = svc.ok("POST", "/datasets", 201, body={"name": name, "kind": "measurements"}, headers=key)["id"]
        svc.ok("POST", f"/datasets/{ds}/measurements", 202, data=ROWS, ctype="text/csv", headers=key)
        made[name] = ds
    for name, key in (("a", a), ("b", b)):
        bodies = svc.ok("GET", f"/datasets/{made[name]}/bodies", headers=key)["items"]
        made[name + "_body"], made[name + "_job"] = bodies[0]["id"], bodies[0]["job_id"]
    for name, key in (("a", a), ("b", b)):
        deadline = time.time() + 600
        while time.time() < deadline:
            job = svc.ok("GET", f"/jobs/{made[name + '_job']}", headers=key)
            if job["state"] in ("SUCCESS", "FAILURE"):
                break
            time.sleep(1.0)
        assert job["state"] == "SUCCESS", job

    for mine, theirs, key in (("a", "b", a), ("b", "a", b)):
        own = [f"/datasets/{made[mine]}", f"/bodies/{made[mine + '_body']}",
               f"/bodies/{made[mine + '_body']}/mesh.glb", f"/jobs/{made[mine + '_job']}"]
        other = [p.replace(made[mine + "_body"], made[theirs + "_body"]).replace(made[mine], made[theirs])
                 .replace(made[mine + "_job"], made[theirs + "_job"]) for p in own]
        for path in own:
            assert svc.call("GET", path, headers=key)[0] == 200, path
        for path in other:
            status, out = svc.call("GET", path, headers=key)
            assert status == 404 and out["detail"].startswith("no "), (path, status, out)
        assert [d["id"] for d in svc.ok("GET", "/datasets", headers=key)["items"]] == [made[mine]]
        assert svc.call("DELETE", f"/datasets/{made[theirs]}", headers=key)[0] == 404

    listed = {d["id"] for d in svc.ok("GET", "/datasets", headers=root)["items"]}
    assert listed == {made["a"], made["b"]}
    assert svc.call("GET", f"/bodies/{made['a_body']}/mesh.glb", headers=root)[0] == 200
    assert svc.call("DELETE", f"/datasets/{made['a']}", headers=root)[0] == 204
    assert svc.call("GET", f"/datasets/{made['a']}", headers=a)[0] == 404
    assert svc.call("GET", f"/datasets/{made['b']}", headers=b)[0] == 200
