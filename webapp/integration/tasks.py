"""The integration's Celery tasks: one attempt of a webhook delivery (retried with its
back-off by Celery), and the scan for events that Celery beat sends."""

from __future__ import annotations

from celery import shared_task

from webapp.integration import delivery, events


@shared_task(bind=True, acks_late=True, ignore_result=True)
def deliver_webhook(self, delivery_id: int) -> None:
    countdown = delivery.attempt(delivery_id)
    if countdown is not None:
        raise self.retry(countdown=countdown, max_retries=None)


@shared_task(ignore_result=True)
def scan_webhook_events() -> int:
    return len(events.scan())
