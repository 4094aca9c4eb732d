"""The OpenAPI docs page (``/docs``, Swagger UI) with its scripts and styles served from the installed
``fastapi-offline`` wheel (Swagger UI 5, which reads FastAPI's OpenAPI 3.1), not from a CDN.

The page's one inline script is allowed by its hash in the page's own Content-Security-Policy; everything
else keeps :data:`evaluation.http_guard.CSP`. ReDoc is not served: its page needs inline styles.
"""

from __future__ import annotations

import base64
import hashlib
import importlib.util
import re
from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

from evaluation.http_guard import CSP

ASSETS = "/docs/assets"
_INLINE_SCRIPT = re.compile(r"<script>(.*?)</script>", re.S)


def swagger_assets() -> Path | None:
    """``fastapi_offline/static`` of the installed wheel (found without importing it)."""
    spec = importlib.util.find_spec("fastapi_offline")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(next(iter(spec.submodule_search_locations))) / "static"
    return path if (path / "swagger-ui-bundle.js").is_file() else None


def _with_script_hashes(page: HTMLResponse) -> HTMLResponse:
    html = page.body.decode()
    hashes = " ".join(f"'sha256-{base64.b64encode(hashlib.sha256(s.encode()).digest()).decode()}'"
                      for s in _INLINE_SCRIPT.findall(html))
    page.headers["Content-Security-Policy"] = CSP.replace("script-src 'self'", f"script-src 'self' {hashes}")
    return page


def install_api_docs(app: FastAPI) -> None:
    """``/docs`` and its assets, when the wheel is installed (else the app has no docs page)."""
    assets = swagger_assets()
    if assets is None or app.openapi_url is None:
        return
    page = _with_script_hashes(get_swagger_ui_html(
        openapi_url=app.openapi_url, title=f"{app.title} - API docs", swagger_js_url=f"{ASSETS}/swagger-ui-bundle.js",
        swagger_css_url=f"{ASSETS}/swagger-ui.css", swagger_favicon_url=f"{ASSETS}/favicon.png",
        oauth2_redirect_url=None))
    app.mount(ASSETS, StaticFiles(directory=assets), name="api-docs-assets")

    def docs() -> HTMLResponse:
        return HTMLResponse(page.body, headers={"Content-Security-Policy": page.headers["Content-Security-Policy"]})

    app.add_api_route("/docs", docs, include_in_schema=False)
