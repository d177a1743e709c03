"""Signals of an assessment's run, for the apps that take part in it (``webapp.live`` runs the
tested half of an external controller's scenarios). The senders know no receiver.

- ``run_planned(sender=Assessment, assessment_id, token, config)``: the plan of run ``token``
  is stored. A receiver that runs the scenarios itself returns the number of tasks it sent;
  when none does (every receiver returns None), the run's batches are sent as usual.
- ``run_reset(sender=Assessment, assessment)``: a fresh start (not a resume) dropped the
  stored results; sent inside the start's transaction.
- ``run_cancelled(sender=Assessment, assessment)``: the run was marked cancelled; sent inside
  the cancel's transaction.
"""

from __future__ import annotations

from django.dispatch import Signal

from webapp.assessments.models import Assessment

run_planned = Signal()
run_reset = Signal()
run_cancelled = Signal()


def taken_over(assessment_id: int, token: str, config: dict) -> int | None:
    """Send ``run_planned``; the number of tasks a receiver sent, None when none took the run."""
    answers = run_planned.send(Assessment, assessment_id=assessment_id, token=token, config=config)
    sent = [n for _, n in answers if n is not None]
    return sent[0] if sent else None
