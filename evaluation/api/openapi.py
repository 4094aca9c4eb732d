"""The OpenAPI schema says what is sent: error bodies are JSON on every route (FastAPI would list them under a
CSV or MCAP route's own media type), and an optional query parameter is absent or a value, never ``null`` (a
query string has none). Unknown query parameters are refused by the query models (:mod:`evaluation.api.query`).
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi


def _tidy(schema: dict[str, Any]) -> dict[str, Any]:
    for path in schema.get("paths", {}).values():
        for operation in path.values():
            for param in operation.get("parameters", []):
                variants = param.get("schema", {}).get("anyOf")
                if param.get("in") == "query" and variants and {"type": "null"} in variants:
                    rest = [v for v in variants if v != {"type": "null"}]
                    extra = {k: v for k, v in param["schema"].items() if k != "anyOf"}
                    param["schema"] = {**(rest[0] if len(rest) == 1 else {"anyOf": rest}), **extra}
            for code, response in operation.get("responses", {}).items():
                content = response.get("content", {})
                if code[0] in "45" and content and "application/json" not in content:
                    response["content"] = {"application/json": next(iter(content.values()))}
    return schema


def install_strict_openapi(app: FastAPI) -> None:
    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = _tidy(get_openapi(title=app.title, version=app.version, description=app.description,
                                                   routes=app.routes))
        return app.openapi_schema

    app.openapi = openapi
