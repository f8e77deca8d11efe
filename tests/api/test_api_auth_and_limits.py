"""The optional API key, and the threat caps (which need a body larger than the other module's)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest
from api_helpers import TestClient, small_scenario

from api.main import create_app
from api.settings import Settings

KEY = "s3cret-key"


@pytest.fixture(scope="module")
def client(new_store_url: Callable[[str], str]) -> Iterator[Any]:
    settings = Settings(store=new_store_url("auth"), workers=1, api_key=KEY, max_threats=10,
                        plan_function="api_fakes:fake_plan", worker_nice=0)
    with TestClient(create_app(settings)) as test_client:
        yield test_client


@pytest.mark.parametrize("path", ["/plans", "/plan/x", "/plan/x/events", "/plan/x/mission"])
def test_without_the_key_every_endpoint_but_health_answers_401(client: Any, path: str) -> None:
    response = client.get(path)
    assert response.status_code == 401
    assert response.headers["www-authenticate"].startswith("Bearer")
    assert response.headers["content-type"] == "application/problem+json"
    assert client.get(path, headers={"X-API-Key": "wrong"}).status_code == 401


def test_the_key_is_accepted_as_a_header_or_a_bearer_token(client: Any) -> None:
    assert client.get("/plans", headers={"X-API-Key": KEY}).status_code == 200
    assert client.get("/plans", headers={"Authorization": f"Bearer {KEY}"}).status_code == 200
    assert client.get("/plan/x", headers={"X-API-Key": KEY}).status_code == 404


def test_health_and_the_docs_need_no_key(client: Any) -> None:
    assert client.get("/healthz").status_code == 200
    schema = client.get("/openapi.json").json()
    assert "APIKeyHeader" in schema["components"]["securitySchemes"]


def test_a_post_without_the_key_is_refused_before_anything_is_queued(client: Any) -> None:
    assert client.post("/plan", json=small_scenario()).status_code == 401
    listing = client.get("/plans", headers={"X-API-Key": KEY}).json()
    assert listing["total"] == 0


@pytest.mark.parametrize("field", ["missiles", "radars"])
def test_more_threats_than_the_cap_get_422_naming_the_list(client: Any, field: str) -> None:
    doc = small_scenario()
    doc[field] = [{"at": [5, 5]}] * 11
    response = client.post("/plan", json=doc, headers={"X-API-Key": KEY})
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", field]
