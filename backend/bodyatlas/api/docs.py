"""/docs (Swagger UI) and /redoc from the files the frontend build ships in dist/api-docs/.

FastAPI's defaults load Swagger UI, ReDoc, their favicon and Google Fonts from CDNs: a blank
page on a machine without internet. The frontend build copies `swagger-ui-dist` and
`redoc`'s standalone bundle into dist/api-docs/ (frontend/vite.config.ts), which the
frontend mount serves; without a built frontend the pages fall back to FastAPI's CDN URLs.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.responses import HTMLResponse

ASSETS = "api-docs"
FILES = ("swagger-ui-bundle.js", "swagger-ui.css", "favicon-32x32.png", "redoc.standalone.js")


def install_docs(app: FastAPI, dist: Path | None) -> None:
    """Add /docs, /docs/oauth2-redirect and /redoc (the app is made with docs_url=redoc_url=None)."""
    local = dist is not None and all((dist / ASSETS / f).is_file() for f in FILES)
    urls = {}
    if local:
        urls = {"swagger_js_url": f"/{ASSETS}/swagger-ui-bundle.js", "swagger_css_url": f"/{ASSETS}/swagger-ui.css",
                "swagger_favicon_url": f"/{ASSETS}/favicon-32x32.png"}
    redoc = ({"redoc_js_url": f"/{ASSETS}/redoc.standalone.js", "redoc_favicon_url": f"/{ASSETS}/favicon-32x32.png",
              "with_google_fonts": False} if local else {})
    oauth2 = "/docs/oauth2-redirect"

    @app.get("/docs", include_in_schema=False)
    def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url=app.openapi_url, title=f"{app.title} - API docs",
                                   oauth2_redirect_url=oauth2, **urls)

    @app.get(oauth2, include_in_schema=False)
    def swagger_ui_redirect() -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()

    @app.get("/redoc", include_in_schema=False)
    def redoc_page() -> HTMLResponse:
        return get_redoc_html(openapi_url=app.openapi_url, title=f"{app.title} - API reference", **redoc)
