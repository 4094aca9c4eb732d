"""The dashboard's pages: the static files of ``web/static`` at ``/`` and the Plotly bundle, served straight from
the installed ``plotly`` wheel so the repository never carries a 5 MB copy that could drift from the pin. The
JSON it reads comes from the evaluation service's API (``evaluation/api/``)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from fastapi import APIRouter, FastAPI, HTTPException, status
from fastapi.responses import FileResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles

router = APIRouter(include_in_schema=False)


def plotly_bundle() -> Path | None:
    """``plotly/package_data/plotly.min.js`` of the installed wheel (found without importing plotly)."""
    spec = importlib.util.find_spec("plotly")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(next(iter(spec.submodule_search_locations))) / "package_data" / "plotly.min.js"
    return path if path.is_file() else None


@router.get("/vendor/plotly.min.js")
def plotly_js() -> FileResponse:
    path = plotly_bundle()
    if path is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail="plotly is not installed: pip install plotly")
    return FileResponse(path, media_type="text/javascript", headers={"Cache-Control": "public, max-age=86400"})


def _api_docs() -> RedirectResponse:
    return RedirectResponse("/docs")


def mount_dashboard(app: FastAPI, static_dir: Path | None) -> None:
    """The dashboard at ``/`` when ``static_dir`` exists (after the API's routes, which it must not shadow),
    else ``/`` redirects to the API docs."""
    if static_dir is not None and static_dir.is_dir():
        app.include_router(router)  # the Plotly bundle, before the catch-all mount
        app.mount("/", StaticFiles(directory=static_dir, html=True), name="dashboard")
    else:
        app.add_api_route("/", _api_docs, include_in_schema=False)
