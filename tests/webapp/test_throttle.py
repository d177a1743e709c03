"""Login attempts are throttled per client address: POST /api/token/ and the login page share
one scoped rate; past it both answer 429 with Retry-After and check no password."""

from __future__ import annotations

import pytest
from django.core.cache import cache
from django.test import Client
from rest_framework.test import APIClient

ADDRESSES = ("127.0.0.1", "10.9.8.7")


@pytest.fixture
def rate_of_3(settings):
    settings.REST_FRAMEWORK = {
        **settings.REST_FRAMEWORK,
        "DEFAULT_THROTTLE_RATES": {"login": "3/min"},
    }
    keys = [f"throttle_login_{a}" for a in ADDRESSES]
    cache.delete_many(keys)  # the counts live in the shared cache (Redis): start from none
    yield
    cache.delete_many(keys)


def token(password: str, **extra):
    return APIClient().post(
        "/api/token/", {"username": "eng", "password": password}, format="json", **extra
    )


def login(password: str, client: Client | None = None):
    return (client or Client()).post("/login/", {"username": "eng", "password": password})


def test_the_token_endpoint_answers_429_past_the_rate_even_to_the_right_password(people, rate_of_3):
    assert [token("wrong").status_code for _ in range(3)] == [400, 400, 400]
    refused = token("pw-eng-123")
    assert refused.status_code == 429
    assert 0 < int(refused["Retry-After"]) <= 60


def test_the_login_page_answers_429_past_the_rate_and_logs_nobody_in(people, rate_of_3):
    assert [login("wrong").status_code for _ in range(3)] == [200, 200, 200]
    client = Client()
    refused = login("pw-eng-123", client)
    assert refused.status_code == 429 and "Too many attempts" in refused.content.decode()
    assert "_auth_user_id" not in client.session


def test_the_page_and_the_endpoint_count_together(people, rate_of_3):
    assert token("wrong").status_code == 400
    assert login("wrong").status_code == 200
    assert token("wrong").status_code == 400
    assert login("pw-eng-123").status_code == 429


def test_another_address_has_its_own_count(people, rate_of_3):
    for _ in range(3):
        token("wrong")
    assert token("pw-eng-123").status_code == 429
    assert token("pw-eng-123", REMOTE_ADDR="10.9.8.7").status_code == 200


def test_a_forwarded_for_header_does_not_give_a_new_count(people, rate_of_3):
    for i in range(3):
        token("wrong", HTTP_X_FORWARDED_FOR=f"192.0.2.{i}")
    assert token("pw-eng-123", HTTP_X_FORWARDED_FOR="192.0.2.99").status_code == 429


def test_below_the_rate_the_right_password_logs_in(people, rate_of_3):
    token("wrong")
    assert token("pw-eng-123").status_code == 200
    assert login("pw-eng-123").status_code == 302
