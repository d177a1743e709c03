"""Signed webhooks: a receiver on 127.0.0.1 verifies every delivery with the standardwebhooks
package, fails the first two attempts and sees the retries a real worker sends after the
back-off (read from the recorded attempt times); the delivery log, a manual redelivery with
the same webhook-id, the disabling after failures in a row, a timeout retried, the events'
bodies with the loop's identity, and the URLs refused against SSRF."""

from __future__ import annotations

import json
import threading
import time
from datetime import datetime, timedelta
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from django.test import Client
from django.utils import timezone
from standardwebhooks.webhooks import Webhook, WebhookVerificationError

from tests.webapp.harness import Worker, make_done_assessment, purge_queue, wait_for
from webapp.integration import delivery, events, imports, outbound
from webapp.integration.models import Delivery, DeliveryStatus, WebhookEndpoint
from webapp.loops.models import LoopAssessment

MODELS = Path(__file__).resolve().parents[1] / "semantic"
PUMP = "urn:example:building1#AHU1_HC_Pump"


class Receiver:
    """An HTTP endpoint on 127.0.0.1 that answers the statuses of ``script`` in turn (then
    200), after ``delay`` s, and records each request: time, headers, body, whether its
    signature verifies with ``secret``."""

    def __init__(self, script=(), delay: float = 0.0):
        self.script = list(script)
        self.delay = delay
        self.secret = ""
        self.seen: list[dict] = []
        receiver = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):  # noqa: N802 - the standard library's name
                body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                headers = {k: v for k, v in self.headers.items()}
                try:
                    Webhook(receiver.secret).verify(body, headers)
                    verified = True
                except WebhookVerificationError:
                    verified = False
                receiver.seen.append(
                    {"at": time.time(), "headers": headers, "body": body, "verified": verified}
                )
                time.sleep(receiver.delay)
                status = receiver.script.pop(0) if receiver.script else 200
                self.send_response(status)
                self.end_headers()

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_port}/hooks/loopcheck"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.server.shutdown()
        self.server.server_close()


def api_for(user) -> Client:
    c = Client()
    c.force_login(user)
    return c


@pytest.fixture
def loopback(settings):
    settings.WEBHOOK_ALLOWED_NETWORKS = ["127.0.0.1/32"]
    settings.WEBHOOK_BACKOFF_S = 1.0
    return settings


def register(people, receiver: Receiver, events_=("assessment.done",)) -> WebhookEndpoint:
    r = api_for(people.engineer).post(
        "/api/v1/webhooks/",
        {"site": people.site_a.pk, "url": receiver.url, "events": list(events_)},
        content_type="application/json",
    )
    assert r.status_code == 201, r.content
    receiver.secret = r.json()["secret"]
    return WebhookEndpoint.objects.get(pk=r.json()["id"])


def _times(d: Delivery, round_: int = 1) -> list[datetime]:
    return [
        datetime.fromisoformat(a["at"])
        for a in d.attempts
        if a.get("round") == round_ and "redelivery" not in a
    ]


@pytest.mark.redis
@pytest.mark.django_db(transaction=True)
def test_a_worker_delivers_signed_retries_with_backoff_and_redelivers(people_tx, loopback):
    people = people_tx
    with Receiver(script=[503, 503]) as receiver:
        endpoint = register(people, receiver)
        report = imports.import_model(
            people.site_a, people.engineer, (MODELS / "ahu_reheater.ttl").read_text(), "brick"
        )
        loop_id = next(lp["loop"] for lp in report["loops"] if lp["id"] == PUMP)
        done = make_done_assessment(people.site_a, people.engineer, name="pump loop")
        LoopAssessment.objects.create(loop_id=loop_id, assessment=done)
        purge_queue()
        worker = Worker(
            concurrency=1,
            extra_env={
                "LOOPCHECK_WEBHOOK_BACKOFF_S": "1",
                "LOOPCHECK_WEBHOOK_ALLOWED_NETWORKS": "127.0.0.1/32",
            },
        ).start()
        try:
            made = events.scan()
            assert len(made) == 1 and events.scan() == []  # one delivery per event
            d = wait_for(
                lambda: Delivery.objects.filter(
                    pk=made[0], status=DeliveryStatus.DELIVERED
                ).first(),
                timeout=60,
                what="the delivery",
            )
            # Three attempts: 503, 503, 200, each signed, all with one webhook-id.
            assert [a["status"] for a in d.attempts] == [503, 503, 200]
            assert len(receiver.seen) == 3 and all(s["verified"] for s in receiver.seen)
            assert {s["headers"]["webhook-id"] for s in receiver.seen} == {d.msg_id}
            # The back-off, from the recorded attempt times: 1 s, then 2 s at least.
            t = _times(d)
            gaps = [(b - a).total_seconds() for a, b in zip(t, t[1:], strict=False)]
            assert gaps[0] >= 1.0 and gaps[1] >= 2.0, gaps
            body = json.loads(receiver.seen[-1]["body"])
            assert body["type"] == "assessment.done"
            assert body["data"]["assessment"]["id"] == done.pk
            assert body["data"]["loop"]["brick_uri"] == PUMP
            assert body["data"]["loop"]["points"]["y"]["brick"] == "urn:example:building1#AHU1_SAT"
            assert d.last_status_code == 200 and d.last_error == ""
            # The log through the API, and a redelivery by hand with the same webhook-id.
            c = api_for(people.engineer)
            log = c.get(f"/api/v1/webhook-deliveries/?endpoint={endpoint.pk}").json()["results"]
            assert [(e["id"], e["status"], len(e["attempts"])) for e in log] == [
                (d.pk, "delivered", 3)
            ]
            r = c.post(f"/api/v1/webhook-deliveries/{d.pk}/redeliver/")
            assert r.status_code == 202, r.content
            wait_for(lambda: len(receiver.seen) == 4, timeout=30, what="the redelivery")
            d = wait_for(
                lambda: Delivery.objects.filter(pk=d.pk, status=DeliveryStatus.DELIVERED).first(),
                timeout=30,
                what="the redelivery's record",
            )
            assert receiver.seen[3]["verified"]
            assert receiver.seen[3]["headers"]["webhook-id"] == d.msg_id
            assert [a["status"] for a in d.attempts if a["round"] == 2 and "status" in a] == [200]
        finally:
            worker.stop()


def test_failures_in_a_row_disable_the_endpoint(people, loopback):
    loopback.WEBHOOK_DISABLE_AFTER = 2
    with Receiver(script=[400, 410]) as receiver:
        endpoint = register(people, receiver)
        ids = [
            Delivery.objects.create(
                endpoint=endpoint,
                event="assessment.done",
                key=f"k{k}",
                msg_id=f"msg_{k}",
                body="{}",
            ).pk
            for k in range(3)
        ]
        # A 4xx is not retried: each delivery fails at once; the second disables the endpoint.
        assert delivery.attempt(ids[0]) is None and delivery.attempt(ids[1]) is None
        endpoint.refresh_from_db()
        assert not endpoint.active
        assert "disabled after 2 deliveries in a row failed" in endpoint.disabled_reason
        assert "410" in endpoint.disabled_reason
        assert delivery.attempt(ids[2]) is None and len(receiver.seen) == 2
        third = Delivery.objects.get(pk=ids[2])
        assert third.status == "failed" and "the endpoint is disabled" in third.last_error
        c = api_for(people.engineer)
        assert c.post(f"/api/v1/webhook-deliveries/{ids[0]}/redeliver/").status_code == 409
        r = c.patch(
            f"/api/v1/webhooks/{endpoint.pk}/", {"active": True}, content_type="application/json"
        )
        assert r.status_code == 200 and r.json()["disabled_reason"] == ""


def test_a_timeout_is_tried_again_after_the_backoff(people, loopback):
    loopback.WEBHOOK_TIMEOUT_S = 0.2
    with Receiver(delay=1.0) as receiver:
        endpoint = register(people, receiver)
        d = Delivery.objects.create(
            endpoint=endpoint, event="assessment.done", key="k", msg_id="msg_t", body="{}"
        )
        assert delivery.attempt(d.pk) == 1.0  # the first retry's delay
        assert delivery.attempt(d.pk) == 2.0  # doubled
        d.refresh_from_db()
        assert d.status == "pending" and "no answer within 0.2 s" in d.last_error
        assert [a["status"] for a in d.attempts] == [None, None]


@pytest.mark.parametrize(
    ("url", "reason"),
    [
        ("ftp://example.org/hook", "only http and https"),
        ("http://user:secret@127.0.0.1/hook", "no user name or password"),
        ("http://127.0.0.2:8080/hook", "resolves to 127.0.0.2"),
        ("http://10.1.2.3/hook", "resolves to 10.1.2.3"),
        ("http://192.168.1.20/hook", "private"),
        ("http://169.254.169.254/latest/meta-data", "resolves to 169.254.169.254"),
        ("http://[::1]:8000/hook", "resolves to ::1"),
        ("http://0.0.0.0/hook", "resolves to 0.0.0.0"),
        ("http://[::ffff:127.0.0.1]/hook", "reserved address"),
        ("http://127.0.0.1:70000/hook", "port"),
        ("http:///hook", "names no host"),
    ],
)
def test_ssrf_targets_are_refused(loopback, url, reason):
    with pytest.raises(outbound.RefusedURL) as caught:
        outbound.check(url)
    assert reason in str(caught.value)


def test_only_https_in_production_and_loopback_only_when_allowed(settings):
    settings.WEBHOOK_ALLOWED_NETWORKS = []
    for url in ("http://127.0.0.1:8080/hook", "http://localhost/hook"):
        with pytest.raises(outbound.RefusedURL, match="a loopback, private or reserved address"):
            outbound.check(url)
    settings.WEBHOOK_ALLOWED_NETWORKS = ["127.0.0.1/32"]
    assert outbound.check("http://127.0.0.1:8080/hook?x=1").path == "/hook?x=1"
    assert outbound.check("https://93.184.215.14/hook").address == "93.184.215.14"  # public
    settings.HTTPS = True
    with pytest.raises(outbound.RefusedURL, match="only https URLs in production"):
        outbound.check("http://93.184.215.14/hook")


def test_endpoints_in_the_api_secret_once_engineers_only(people, loopback):
    c = api_for(people.engineer)
    r = c.post(
        "/api/v1/webhooks/",
        {"site": people.site_a.pk, "url": "http://10.0.0.5/hook", "events": ["assessment.done"]},
        content_type="application/json",
    )
    assert r.status_code == 400 and "resolves to 10.0.0.5" in r.json()["url"][0]
    r = c.post(
        "/api/v1/webhooks/",
        {"site": people.site_a.pk, "url": "http://127.0.0.1:9/h", "events": ["nope"]},
        content_type="application/json",
    )
    assert r.status_code == 400 and "events" in r.json()
    r = c.post(
        "/api/v1/webhooks/",
        {
            "site": people.site_a.pk,
            "url": "http://127.0.0.1:9/h",
            "events": ["loop.status_changed"],
        },
        content_type="application/json",
    )
    assert r.status_code == 201 and r.json()["secret"].startswith("whsec_")
    pk = r.json()["id"]
    assert "secret" not in c.get(f"/api/v1/webhooks/{pk}/").json()
    assert api_for(people.viewer).get(f"/api/v1/webhooks/{pk}/").status_code == 200
    r = api_for(people.viewer).post(
        "/api/v1/webhooks/",
        {"site": people.site_a.pk, "url": "http://127.0.0.1:9/h", "events": ["assessment.done"]},
        content_type="application/json",
    )
    assert r.status_code == 403
    assert api_for(people.outsider).get(f"/api/v1/webhooks/{pk}/").status_code == 404


@pytest.mark.redis
def test_the_scan_makes_each_event_once_with_its_body(people, loopback):
    from tests.webapp.harness import make_system_model
    from webapp.assessments.models import Status
    from webapp.live.models import LiveSession
    from webapp.loops import records
    from webapp.measured.models import Calibration, Trend

    every = ["assessment.failed", "live_session.ended", "calibration.done", "loop.status_changed"]
    with Receiver() as receiver:
        endpoint = register(people, receiver, every)
        loop = records.create(
            {"name": "L", "kp": 1, "ti": 100, "y_point": "y"}, people.site_a, people.engineer
        )
        purge_queue()
        assert events.scan() == []  # the loop's first status is recorded, nothing sent
        a = make_done_assessment(people.site_a, people.engineer, name="failed later")
        a.status, a.error = Status.FAILED, {"code": "x", "message": "it broke"}
        a.save()
        now = timezone.now()
        LiveSession.objects.create(
            assessment=a, index=0, token="t" * 32, state="timed_out", finished_at=now
        )
        model = make_system_model(people.site_a, people.engineer)
        trend = Trend.objects.create(
            site=people.site_a,
            system_model=model,
            name="t",
            original_filename="t.csv",
            sha256="0" * 64,
            size_bytes=1,
        )
        Calibration.objects.create(
            site=people.site_a, trend=trend, name="cal", request={}, status="done", finished_at=now
        )
        LoopAssessment.objects.create(
            loop=loop, assessment=make_done_assessment(people.site_a, people.engineer)
        )
        made = events.scan(now=now + timedelta(seconds=1))
        purge_queue()
    by_event = {d.event: json.loads(d.body) for d in Delivery.objects.filter(pk__in=made)}
    assert set(by_event) == set(every) and events.scan() == []
    assert by_event["assessment.failed"]["data"]["assessment"]["error"]["message"] == "it broke"
    assert by_event["live_session.ended"]["data"]["live_session"]["state"] == "timed_out"
    assert by_event["calibration.done"]["data"]["calibration"]["trend"] == trend.pk
    change = by_event["loop.status_changed"]["data"]
    assert change["status"]["before"] == "not assessable" and change["loop"]["id"] == loop.pk
    assert all(d.endpoint_id == endpoint.pk for d in Delivery.objects.all())
