"""/docs and /redoc work with no network: every asset comes from the service itself; and the
OpenAPI document is complete (every scenario field described, caps, problem bodies, security,
examples)."""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterator
from typing import Any
from urllib.parse import urljoin

import pytest
from api_helpers import TestClient
from repo_paths import REPO_ROOT

from api.main import create_app
from api.settings import Settings


@pytest.fixture(scope="module")
def client(new_store_url: Callable[[str], str]) -> Iterator[Any]:
    settings = Settings(store=new_store_url("docs"), workers=1,
                        plan_function="api_fakes:fake_plan", worker_nice=0,
                        max_waypoints=40)
    with TestClient(create_app(settings)) as test_client:
        yield test_client


def references(html: str) -> list[str]:
    return re.findall(r"""(?:src|href)\s*=\s*["']([^"']+)["']""", html) + re.findall(
        r"""(?:url|spec-url)\s*[:=]\s*["']([^"']+)["']""", html)


@pytest.mark.parametrize("page", ["/docs", "/redoc"])
def test_the_documentation_pages_load_every_asset_from_the_service(client: Any,
                                                                   page: str) -> None:
    response = client.get(page)
    assert response.status_code == 200
    html = response.text
    assert "http://" not in html and "https://" not in html, html
    assets = references(html)
    assert any(a.endswith(".js") for a in assets) and "/openapi.json" in assets
    for asset in assets:
        assert asset.startswith("/"), asset
        fetched = client.get(urljoin(page, asset))
        assert fetched.status_code == 200, asset
        assert len(fetched.content) > 100, asset
    if page == "/docs":
        assert any(a.endswith(".css") for a in assets)


def test_the_vendored_assets_keep_their_licences(client: Any) -> None:
    for path in ("/docs-assets/swagger-ui/LICENSE", "/docs-assets/redoc/LICENSE",
                 "/docs-assets/VERSIONS"):
        assert client.get(path).status_code == 200, path


def _properties(schema: dict[str, Any]) -> Iterator[tuple[str, dict[str, Any]]]:
    yield from schema.get("properties", {}).items()


def test_every_field_of_every_model_is_described(client: Any) -> None:
    components = client.get("/openapi.json").json()["components"]["schemas"]
    missing = [f"{model}.{name}" for model, schema in components.items()
               for name, prop in _properties(schema) if not prop.get("description")]
    assert missing == [], "describe these (api/openapi.py SCENARIO_DOCS or the model's Field)"


def test_the_schema_states_the_caps_and_the_algorithms(client: Any) -> None:
    components = client.get("/openapi.json").json()["components"]["schemas"]
    planner = components["PlannerSettings"]["properties"]
    assert planner["waypoints"]["maximum"] == 40
    assert "separate-jade" in planner["algorithm"]["enum"]
    assert planner["seed"]["maximum"] == 2**64 - 1
    assert components["Scenario"]["properties"]["missiles"]["maxItems"] == 500
    assert components["Missile"]["properties"]["radius"]["maximum"] == 10_000


def test_the_result_model_carries_verification_and_flyability(client: Any) -> None:
    components = client.get("/openapi.json").json()["components"]["schemas"]
    result = components["ResultDocument"]["properties"]
    assert {"verification", "flyable", "unflyable_reasons", "metrics", "input"} <= set(result)
    assert "collision_free" in components["Verification"]["properties"]


def test_errors_are_documented_as_problem_documents_and_the_key_as_a_scheme(
        client: Any) -> None:
    schema = client.get("/openapi.json").json()
    assert {"APIKeyHeader", "HTTPBearer"} <= set(schema["components"]["securitySchemes"])
    for path, operations in schema["paths"].items():
        for method, operation in operations.items():
            for code, response in operation["responses"].items():
                if int(code) >= 400:
                    assert list(response["content"]) == ["application/problem+json"], (
                        path, method, code)
    assert "HTTPValidationError" not in schema["components"]["schemas"]


def test_the_examples_come_from_the_committed_scenarios(client: Any) -> None:
    schema = client.get("/openapi.json").json()
    body = schema["paths"]["/plan"]["post"]["requestBody"]["content"]["application/json"]
    assert body["schema"] == {"$ref": "#/components/schemas/Scenario"}
    assert {"paper-7", "paper-30", "flank-30"} <= set(body["examples"])
    assert body["examples"]["paper-7"]["value"]["name"] == "paper-7"


def test_the_example_answer_is_a_valid_job_of_a_committed_scenario(client: Any) -> None:
    from api.models import JobStatus
    from api.openapi import example_job
    from gcs_planner.result import PlanResult

    doc = example_job()
    assert doc is not None
    job = JobStatus.model_validate(doc)
    assert job.status == "succeeded" and job.result is not None
    assert PlanResult.from_dict(doc["result"]).scenario.name == "paper-7"
    schema = client.get("/openapi.json").json()
    answer = schema["paths"]["/plan/{job_id}"]["get"]["responses"]["200"]["content"]
    assert answer["application/json"]["example"]["id"] == doc["id"]


def documented_operations(markdown: str) -> set[tuple[str, str]]:
    """(method, path with its parameters as {}) of every row of the docs' endpoint tables: a
    first cell such as ``GET`, `HEAD /plan/{id}`` or ``GET /docs`, `/redoc``."""
    found: set[tuple[str, str]] = set()
    for line in markdown.splitlines():
        if not line.startswith("| `"):
            continue
        cell = re.split(r"(?<!\\)\|", line)[1]
        methods: list[str] = []
        pending: list[str] = []
        for token in re.findall(r"\b(?:GET|HEAD|POST|PUT|DELETE)\b|(?<![\w}])/[^\s`?\\]*", cell):
            if not token.startswith("/"):
                pending.append(token)
                continue
            methods, pending = (pending or methods), []
            found |= {(m, re.sub(r"\{[^}]*\}", "{}", token)) for m in methods}
    return found


def test_docs_service_md_lists_every_operation_and_every_setting(client: Any) -> None:
    text = (REPO_ROOT / "docs" / "service.md").read_text(encoding="utf-8")
    documented = documented_operations(text)
    schema = client.get("/openapi.json").json()
    operations = {(method.upper(), re.sub(r"\{[^}]*\}", "{}", path))
                  for path, item in schema["paths"].items() for method in item}
    assert operations - documented == set()
    missing = [f"GCS_{name.upper()}" for name in Settings.model_fields
               if f"`GCS_{name.upper()}`" not in text]
    assert missing == []


def test_the_operation_reader_takes_shared_methods_and_leaves_queries_out() -> None:
    rows = ("| `GET`, `HEAD /plan/{id}/mission?format=items\\|qgc` | x |\n"
            "| `GET /docs`, `/redoc` | y |\n| `POST /plan/{id}/upload` `{\"endpoint\"}` | z |")
    assert documented_operations(rows) == {
        ("GET", "/plan/{}/mission"), ("HEAD", "/plan/{}/mission"), ("GET", "/docs"),
        ("GET", "/redoc"), ("POST", "/plan/{}/upload")}


def test_every_schema_the_openapi_document_refers_to_is_in_it(client: Any) -> None:
    schema = client.get("/openapi.json").json()
    text = json.dumps(schema)
    referred = set(re.findall(r'"#/components/schemas/([^"]+)"', text))
    assert referred - set(schema["components"]["schemas"]) == set()
    # a request body parsed by its route is described by its model
    upload = schema["paths"]["/plan/{job_id}/upload"]["post"]["requestBody"]
    assert upload["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/UploadRequest"}
    assert "endpoint" in schema["components"]["schemas"]["UploadRequest"]["properties"]
