"""/docs and /redoc work offline: the browser aborts every request that does not go to the server."""

import json
import urllib.request

import pytest

from .conftest import ARTIFACTS, run_node

pytestmark = pytest.mark.e2e

METHODS = {"get", "post", "put", "delete", "patch"}


def test_swagger_ui_and_redoc_render_every_operation_with_the_network_blocked(server):
    with urllib.request.urlopen(server + "/openapi.json", timeout=30) as r:
        spec = json.loads(r.read())
    n_operations = sum(1 for item in spec["paths"].values() for m in item if m in METHODS)
    assert n_operations > 30
    result = json.loads(run_node("docs.mjs", server, str(ARTIFACTS)))
    for name, page in result.items():
        assert page["blocked"] == [], f"{name} asked the internet for {page['blocked']}"
        assert page["operations"] == n_operations, (name, page["operations"], n_operations)
        assert page["consoleErrors"] == [], (name, page["consoleErrors"])
        assert "/api-docs/" in " ".join(page["local"]), (name, page["local"])  # the shipped assets, not a CDN
    assert "/api-docs/swagger-ui-bundle.js" in result["swagger"]["local"]
    assert "/api-docs/redoc.standalone.js" in result["redoc"]["local"]
