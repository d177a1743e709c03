"""A protocol's life: a draft (edited, its document rendered from the records as they stand),
accepted once (who and when; content, evidence, HTML and PDF fixed with their SHA-256), then
only read, amended (a new draft version pointing to it) or checked against a PDF.
"""

from __future__ import annotations

import hashlib
from typing import Any

from django.db import transaction
from django.utils import timezone

from assessment.report import pdf
from assessment.report import protocol as document
from webapp.protocols import content as contents
from webapp.protocols.models import Protocol, Result, SignedError


class ProtocolError(ValueError):
    """A request a protocol cannot take, in words for the person (400, or 409 when signed)."""

    def __init__(self, message: str, *, signed: bool = False):
        super().__init__(message)
        self.signed = signed


def new_draft(assessment, *, user, loop=None) -> Protocol:
    """A first draft for an assessment, judged by its criteria as they are now."""
    if assessment.status != "done":
        raise ProtocolError("the assessment has not finished: a protocol judges a done run")
    p = Protocol.objects.create(
        site=assessment.site,
        loop=loop if loop is not None else contents.loop_of(assessment),
        assessment=assessment,
        acceptance=contents.criteria_for(assessment),
        created_by=user,
    )
    p.number = p.pk
    p.save(update_fields=["number"])
    return p


def edit(p: Protocol, *, remarks=None, result=None, trend=None, measured=None) -> Protocol:
    """Change a draft's remarks, result, trend or its step test's points; a signed protocol
    refuses (ProtocolError, signed)."""
    if p.signed:
        raise ProtocolError("a signed protocol cannot be edited: amend it", signed=True)
    if result not in (None, "") and result not in Result.values:
        raise ProtocolError(f"result: one of {', '.join(Result.values)}, not '{result}'")
    if remarks is not None:
        p.remarks = remarks
    if result is not None:
        p.result = result
    if trend is not None or measured is not None:
        p.trend = trend
        p.measured = measured or {}
        if trend is not None:
            contents.measured_part(p, p.acceptance, "")  # a bad point is refused here
    try:
        p.save()
    except SignedError as exc:  # signed meanwhile by another request
        raise ProtocolError(str(exc), signed=True) from None
    return p


def seal_of(p: Protocol) -> dict[str, Any]:
    if not p.signed:
        return {"status": "draft"}
    return {
        "status": "signed",
        "accepted_by": _name(p.accepted_by),
        "accepted_at": p.accepted_at.isoformat(),
        "content_sha256": p.content_sha256,
        "evidence": p.evidence or {},
    }


def _name(user) -> str:
    full = user.get_full_name() if user is not None else ""
    return f"{full} ({user.username})" if full else (user.username if user else "")


def html_of(p: Protocol) -> str:
    """The document: the stored one of a signed protocol, else rendered now."""
    if p.signed:
        return p.html
    doc, figures, _ = contents.build(p)
    return document.protocol_html(doc, figures, seal_of(p))


def pdf_of(p: Protocol) -> bytes:
    """The PDF: the stored one of a signed protocol (its SHA-256 is ``pdf_sha256``), else a
    draft's, made now."""
    return bytes(p.pdf) if p.signed else pdf.pdf_bytes(html_of(p))


def accept(p: Protocol, *, user, remarks: str | None = None, result: str | None = None):
    """Accept a draft: the result (with remarks if "accepted with remarks"), who and when,
    the content and evidence with their SHA-256, the HTML and the PDF that carries it."""
    with transaction.atomic():
        p = Protocol.objects.select_for_update().get(pk=p.pk)
        if p.signed:
            raise ProtocolError("this protocol is signed already", signed=True)
        if remarks is not None:
            p.remarks = remarks
        if result is not None:
            p.result = result
        if p.result not in Result.values:
            raise ProtocolError("result: choose accepted, accepted with remarks or rejected")
        if p.result == Result.WITH_REMARKS and not p.remarks.strip():
            raise ProtocolError("remarks: say what the remarks are")
        doc, figures, evidence = contents.build(p)
        p.accepted_by, p.accepted_at = user, timezone.now()
        doc["accepted"] = {"by": _name(user), "at": p.accepted_at.isoformat()}
        p.content, p.evidence = doc, evidence
        p.content_sha256 = contents.canonical_sha256({"content": doc, "evidence": evidence})
        p.html = document.protocol_html(doc, figures, seal_of(p))
        p.pdf = pdf.pdf_bytes(p.html)
        p.pdf_sha256 = hashlib.sha256(p.pdf).hexdigest()
        p.save()  # the one write of a signed protocol: its stored row is a draft still
    return p


def amend(p: Protocol, *, user) -> Protocol:
    """A new draft version of a signed protocol that points to it (one amendment per
    version: the chain stays a line)."""
    if not p.signed:
        raise ProtocolError("a draft is edited, not amended")
    if Protocol.objects.filter(previous=p).exists():
        raise ProtocolError("this version is amended already: amend the latest", signed=True)
    return Protocol.objects.create(
        site=p.site,
        loop=p.loop,
        assessment=p.assessment,
        trend=p.trend,
        number=p.number,
        version=p.version + 1,
        previous=p,
        acceptance=contents.criteria_for(p.assessment),
        measured=p.measured,
        remarks=p.remarks,
        created_by=user,
    )


def verify(p: Protocol, data: bytes) -> dict[str, Any]:
    """Whether ``data`` is this protocol's signed PDF (see :func:`verify_digest`)."""
    return verify_digest(p, hashlib.sha256(data).hexdigest())


def verify_digest(p: Protocol, digest: str) -> dict[str, Any]:
    """Whether a PDF of SHA-256 ``digest`` is this protocol's signed one: {"protocol",
    "version", "sha256", "signed_sha256", "matches", "matches_version" (the version of the
    same protocol whose PDF it is, or None), "content_sha256"}."""
    other = (
        Protocol.objects.filter(number=p.number, pdf_sha256=digest)
        .values_list("version", flat=True)
        .first()
    )
    return {
        "protocol": p.number,
        "version": p.version,
        "sha256": digest,
        "signed_sha256": p.pdf_sha256 or None,
        "matches": bool(p.pdf_sha256) and digest == p.pdf_sha256,
        "matches_version": other,
        "content_sha256": p.content_sha256 or None,
    }
