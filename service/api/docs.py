"""``GET /docs``: the interactive API docs (Swagger UI), served entirely from this host.

FastAPI's default page loads Swagger UI's script and style from a CDN, so it is blank on an
offline network. Here they come from the installed ``swagger-ui-bundle-v2`` package (Swagger UI
5, which reads the OpenAPI 3.1 document FastAPI writes), mounted under ``/docs/assets``.
"""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles
from swagger_ui_bundle import swagger_ui_path

DOCS_URL = "/docs"
ASSETS_URL = "/docs/assets"


def install_docs(app: FastAPI, openapi_url: str) -> None:
    """Add the docs page and its assets to ``app`` (ReDoc is not offered)."""
    app.mount(ASSETS_URL, StaticFiles(directory=str(swagger_ui_path)), name="swagger-ui")

    @app.get(DOCS_URL, include_in_schema=False)
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=openapi_url,
            title=f"{app.title} - API docs",
            swagger_js_url=f"{ASSETS_URL}/swagger-ui-bundle.js",
            swagger_css_url=f"{ASSETS_URL}/swagger-ui.css",
            swagger_favicon_url=f"{ASSETS_URL}/favicon-32x32.png",
        )
