"""The protocols in the REST API: a protocol's state and hashes, and the check of a PDF
(``protocols/<id>/verify``: POST the file as ``file``, or GET with ``?sha256=`` of it).
Members of the site read and check; nothing here changes a protocol."""

from __future__ import annotations

import re

from django.shortcuts import get_object_or_404
from drf_spectacular.utils import extend_schema
from rest_framework import serializers
from rest_framework.response import Response
from rest_framework.views import APIView

from webapp.protocols import sealing
from webapp.protocols.models import Protocol
from webapp.sites import access

#: The largest PDF checked (bytes).
MAX_PDF_BYTES = 50 * 1024 * 1024
_HEX = re.compile(r"^[0-9a-fA-F]{64}$")
_UPLOAD = {
    "multipart/form-data": {
        "type": "object",
        "properties": {"file": {"type": "string", "format": "binary"}},
    }
}


def _protocol(request, pk: int) -> Protocol:
    return get_object_or_404(access.visible(Protocol.objects.all(), request.user), pk=pk)


class VerifySerializer(serializers.Serializer):
    protocol = serializers.IntegerField()
    version = serializers.IntegerField()
    sha256 = serializers.CharField()
    signed_sha256 = serializers.CharField(allow_null=True)
    matches = serializers.BooleanField()
    matches_version = serializers.IntegerField(allow_null=True)
    content_sha256 = serializers.CharField(allow_null=True)


class ProtocolSerializer(serializers.ModelSerializer):
    status = serializers.SerializerMethodField()
    accepted_by = serializers.SerializerMethodField()
    statement = serializers.SerializerMethodField()

    class Meta:
        model = Protocol
        fields = [
            "id",
            "number",
            "version",
            "previous",
            "site",
            "loop",
            "assessment",
            "trend",
            "status",
            "result",
            "remarks",
            "accepted_by",
            "accepted_at",
            "content_sha256",
            "pdf_sha256",
            "evidence",
            "acceptance",
            "statement",
        ]

    def get_status(self, p: Protocol) -> str:
        return "signed" if p.signed else "draft"

    def get_accepted_by(self, p: Protocol) -> str | None:
        return p.accepted_by.username if p.accepted_by_id else None

    def get_statement(self, p: Protocol) -> str | None:
        judged = (p.content or {}).get("acceptance") or {}
        return judged.get("statement")


class ProtocolDetail(APIView):
    @extend_schema(responses=ProtocolSerializer)
    def get(self, request, pk: int):
        return Response(ProtocolSerializer(_protocol(request, pk)).data)


class ProtocolVerify(APIView):
    """Whether a PDF is this protocol's signed one: its SHA-256 against the stored one."""

    @extend_schema(responses=VerifySerializer)
    def get(self, request, pk: int):
        p = _protocol(request, pk)
        digest = (request.query_params.get("sha256") or "").strip().lower()
        if not _HEX.match(digest):
            return Response({"sha256": ["64 hexadecimal digits of the PDF's SHA-256"]}, 400)
        return Response(sealing.verify_digest(p, digest))

    @extend_schema(request=_UPLOAD, responses=VerifySerializer)
    def post(self, request, pk: int):
        p = _protocol(request, pk)
        upload = request.FILES.get("file")
        if upload is None:
            return Response({"file": ["the PDF to check, as the multipart field 'file'"]}, 400)
        if upload.size > MAX_PDF_BYTES:
            return Response({"file": [f"at most {MAX_PDF_BYTES // 2**20} MB"]}, 400)
        return Response(sealing.verify(p, upload.read()))
