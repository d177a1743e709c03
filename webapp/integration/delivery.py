"""One attempt of a webhook delivery: signed per Standard Webhooks (``webhook-id``,
``webhook-timestamp``, ``webhook-signature`` by the ``standardwebhooks`` package), sent to the
endpoint's checked address (``outbound``), recorded with its time.

A timeout, a refused connection, a 5xx, 408 or 429 is tried again after
``settings.WEBHOOK_BACKOFF_S`` seconds, doubling each time, up to ``settings.WEBHOOK_RETRIES``
retries; any other answer of 300 or more, a URL that is refused (SSRF) or the last retry's
failure fails the delivery for good. ``settings.WEBHOOK_DISABLE_AFTER`` deliveries in a row
that failed for good disable the endpoint, with the reason. A redelivery (``redeliver``) starts
a new round of attempts with the same ``webhook-id``, so a receiver that has it already drops it.
"""

from __future__ import annotations

from django.conf import settings
from django.db import transaction
from django.utils import timezone
from standardwebhooks.webhooks import Webhook

from webapp.integration import outbound
from webapp.integration.models import Delivery, DeliveryStatus, WebhookEndpoint

RETRY_STATUSES = {408, 429}
USER_AGENT = "Loopcheck-Webhooks/1"


def headers(secret: str, msg_id: str, moment, body: str) -> dict[str, str]:
    """The headers of a signed delivery."""
    return {
        "Content-Type": "application/json",
        "User-Agent": USER_AGENT,
        "webhook-id": msg_id,
        "webhook-timestamp": str(int(moment.timestamp())),
        "webhook-signature": Webhook(secret).sign(msg_id, moment, body),
    }


def _round(d: Delivery) -> int:
    return max((a.get("round", 1) for a in d.attempts), default=1)


def _tries_in_round(d: Delivery, n: int) -> int:
    return sum(1 for a in d.attempts if a.get("round", 1) == n and "redelivery" not in a)


def _retryable(answer: outbound.Answer) -> bool:
    return answer.status is None or answer.status >= 500 or answer.status in RETRY_STATUSES


def _finish(d: Delivery, status: str) -> None:
    d.status = status
    d.finished_at = timezone.now()
    d.save(update_fields=["status", "attempts", "last_status_code", "last_error", "finished_at"])
    with transaction.atomic():
        ep = WebhookEndpoint.objects.select_for_update().get(pk=d.endpoint_id)
        if status == DeliveryStatus.DELIVERED:
            ep.failures_in_a_row = 0
        else:
            ep.failures_in_a_row += 1
            if ep.active and ep.failures_in_a_row >= settings.WEBHOOK_DISABLE_AFTER:
                ep.active = False
                ep.disabled_reason = (
                    f"disabled after {ep.failures_in_a_row} deliveries in a row failed; the "
                    f"last: {d.last_error}"
                )[:500]
        ep.save(update_fields=["failures_in_a_row", "active", "disabled_reason"])


def _send(d: Delivery, moment) -> outbound.Answer:
    try:
        target = outbound.check(d.endpoint.url)
    except outbound.RefusedURL as exc:
        return outbound.Answer(None, f"refused: {exc}", 0.0)
    return outbound.post(
        target,
        d.body.encode(),
        headers(d.endpoint.secret, d.msg_id, moment, d.body),
        timeout=settings.WEBHOOK_TIMEOUT_S,
    )


def attempt(delivery_id: int) -> float | None:
    """Try the delivery once; the seconds until the next try, or None when it is over."""
    d = Delivery.objects.select_related("endpoint").filter(pk=delivery_id).first()
    if d is None or d.status != DeliveryStatus.PENDING:
        return None
    if not d.endpoint.active:
        d.last_error = f"the endpoint is disabled: {d.endpoint.disabled_reason}"
        d.status, d.finished_at = DeliveryStatus.FAILED, timezone.now()
        d.save(update_fields=["status", "last_error", "finished_at"])
        return None
    moment = timezone.now()
    answer = _send(d, moment)
    n = _round(d)
    d.attempts = [
        *d.attempts,
        {
            "round": n,
            "at": moment.isoformat(),
            "status": answer.status,
            "error": answer.error,
            "duration_s": round(answer.duration_s, 3),
        },
    ]
    d.last_status_code, d.last_error = answer.status, answer.error
    if answer.status is not None and 200 <= answer.status < 300:
        _finish(d, DeliveryStatus.DELIVERED)
        return None
    tries = _tries_in_round(d, n)
    if (
        _retryable(answer)
        and not answer.error.startswith("refused:")
        and tries <= settings.WEBHOOK_RETRIES
    ):
        d.save(update_fields=["attempts", "last_status_code", "last_error"])
        return settings.WEBHOOK_BACKOFF_S * 2 ** (tries - 1)
    _finish(d, DeliveryStatus.FAILED)
    return None


def redeliver(d: Delivery) -> Delivery:
    """Start a new round of attempts of ``d`` (the caller queues it)."""
    n = _round(d) + 1 if d.attempts else 1
    d.attempts = [*d.attempts, {"round": n, "redelivery": True, "at": timezone.now().isoformat()}]
    d.status, d.finished_at = DeliveryStatus.PENDING, None
    d.save(update_fields=["attempts", "status", "finished_at"])
    return d
