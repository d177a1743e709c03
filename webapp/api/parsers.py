"""The API's JSON parser: a body's size and depth are checked before it is parsed, and NaN,
Infinity or an overflowing number are refused, so a hostile body is a JSON 400, never a 500."""

from __future__ import annotations

from django.conf import settings
from django.core.exceptions import RequestDataTooBig
from rest_framework.exceptions import ParseError
from rest_framework.parsers import JSONParser
from rest_framework.response import Response

from assessment.config import jsonguard
from assessment.errors import ConfigError


class GuardedJSONParser(JSONParser):
    def parse(self, stream, media_type=None, parser_context=None):
        limit = settings.DATA_UPLOAD_MAX_MEMORY_SIZE
        body = stream.read(limit + 1) if stream is not None else b""
        if len(body) > limit:
            raise ParseError(f"the request body is larger than {limit // 1024**2} MB")
        try:
            data = jsonguard.parse(body)
        except ConfigError as exc:
            raise ParseError(exc.issues[0].message) from None
        issues = jsonguard.nonfinite_issues(data)
        if issues:
            raise ParseError("; ".join(f"{i.pointer}: {i.message}" for i in issues))
        return data


def exception_handler(exc, context):
    """DRF's handler, and a JSON 400 for a body over Django's size limit (a form or upload
    body that Django refuses before the parser sees it)."""
    # Imported when called: rest_framework.views reads the parser classes (this module) from
    # the settings while it is being defined, so importing it at the top is a circle.
    from rest_framework.views import exception_handler as drf_handler

    if isinstance(exc, RequestDataTooBig):
        limit = settings.DATA_UPLOAD_MAX_MEMORY_SIZE // 1024**2
        return Response({"detail": f"the request body is larger than {limit} MB"}, status=400)
    return drf_handler(exc, context)
