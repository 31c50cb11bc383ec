"""/docs and /redoc point at the assets the frontend build ships (tests/e2e/test_docs.py renders them offline)."""

from __future__ import annotations

import re

from fastapi.testclient import TestClient

from bodyatlas.api.docs import ASSETS, FILES


def _external_urls(html: str) -> list[str]:
    return re.findall(r"(?:src|href)=[\"'](https?://[^\"']+)", html) + re.findall(r"url: ?[\"'](https?://[^\"']+)", html)


def test_docs_pages_load_only_shipped_assets_when_the_frontend_is_built(app_with, tmp_path):
    dist = tmp_path / "dist"
    (dist / ASSETS).mkdir(parents=True)
    (dist / "index.html").write_text("<html></html>")
    for name in FILES:
        (dist / ASSETS / name).write_bytes(b"/* asset */")
    with TestClient(app_with(frontend_dir=dist), base_url="http://127.0.0.1", client=("127.0.0.1", 50000)) as c:
        for path, asset in (("/docs", "swagger-ui-bundle.js"), ("/redoc", "redoc.standalone.js")):
            r = c.get(path)
            assert r.status_code == 200 and f"/{ASSETS}/{asset}" in r.text
            assert _external_urls(r.text) == [], (path, _external_urls(r.text))
            assert c.get(f"/{ASSETS}/{asset}").content == b"/* asset */"  # served by the frontend mount
        assert c.get("/docs/oauth2-redirect").status_code == 200


def test_docs_fall_back_to_fastapis_cdn_without_a_built_frontend(app_with, tmp_path):
    with TestClient(app_with(frontend_dir=tmp_path / "missing"), base_url="http://127.0.0.1",
                    client=("127.0.0.1", 50000)) as c:
        r = c.get("/docs")
        assert r.status_code == 200 and _external_urls(r.text) and f"/{ASSETS}/" not in r.text
