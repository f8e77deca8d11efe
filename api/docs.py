"""/docs (Swagger UI) and /redoc (ReDoc) with every asset served by the service itself from
``api/static`` (vendored from the npm registry by ``api/static/vendor.sh``, licences beside
them): the pages work on a ground station with no internet connection."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

STATIC = Path(__file__).resolve().parent / "static"
#: Where the vendored assets are mounted.
ASSETS = "/docs-assets"


def install(app: FastAPI, *, openapi_url: str = "/openapi.json") -> None:
    app.mount(ASSETS, StaticFiles(directory=STATIC), name="docs-assets")
    favicon = f"{ASSETS}/swagger-ui/favicon-32x32.png"

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=openapi_url, title=f"{app.title} - API documentation",
            swagger_js_url=f"{ASSETS}/swagger-ui/swagger-ui-bundle.js",
            swagger_css_url=f"{ASSETS}/swagger-ui/swagger-ui.css",
            swagger_favicon_url=favicon,
            # no badge fetched from an online validator
            swagger_ui_parameters={"validatorUrl": None, "deepLinking": True,
                                   "persistAuthorization": True},
        )

    @app.get("/redoc", include_in_schema=False)
    async def redoc() -> HTMLResponse:
        return get_redoc_html(openapi_url=openapi_url, title=f"{app.title} - API reference",
                              redoc_js_url=f"{ASSETS}/redoc/redoc.standalone.js",
                              redoc_favicon_url=favicon, with_google_fonts=False)
