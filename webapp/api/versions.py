"""The API's versions: /api/v1/ is the current one; the unversioned /api/ paths are its
deprecated aliases for one release (docs/api.md has the policy).

Every URL module of the API is included once, in ``api/urls.py``; ``webapp.api.v1`` and
``webapp.api.unversioned`` serve that one map under /api/v1/ and under /api/ (the URL
namespaces ``v1`` and ``unversioned``). An answer under /api/ carries ``Deprecation`` (RFC 9745:
the moment of the deprecation, ``@`` seconds since the epoch) and ``Link`` to the same
resource under /api/v1/ (``rel="successor-version"``) and to the policy (``rel="deprecation"``).
Each version has its own OpenAPI document, generated from its own URL map (``urlconf_of``).
"""

from __future__ import annotations

from datetime import UTC, datetime

from drf_spectacular.generators import SchemaGenerator

CURRENT = "v1"
#: URL namespace of the deprecated aliases.
UNVERSIONED = "unversioned"
#: The URL map of each version's OpenAPI document (the aliases have theirs, all deprecated).
URLCONFS = {CURRENT: "webapp.api.v1", UNVERSIONED: "webapp.api.unversioned"}
#: When the unversioned paths were deprecated (the release that added /api/v1/).
DEPRECATED_SINCE = datetime(2026, 12, 24, tzinfo=UTC)
#: The deprecation policy, as the ``Link`` header names it (served with the API's docs).
POLICY_PATH = "/api/v1/docs/"


def version_of(request) -> str | None:
    """The API version a request was routed to (None outside the API)."""
    match = getattr(request, "resolver_match", None)
    namespaces = match.namespaces if match is not None else []
    for name in namespaces:
        if name in URLCONFS:
            return name
    return None


def urlconf_of(request) -> str:
    return URLCONFS.get(version_of(request) or CURRENT, URLCONFS[CURRENT])


def successor_path(path: str) -> str:
    """/api/x/ -> /api/v1/x/."""
    return "/api/" + CURRENT + "/" + path[len("/api/") :]


def deprecation_headers(get_response):
    """Middleware: the headers of a deprecated alias on every answer routed through one."""

    def middleware(request):
        response = get_response(request)
        if version_of(request) == UNVERSIONED:
            response["Deprecation"] = f"@{int(DEPRECATED_SINCE.timestamp())}"
            response["Link"] = (
                f'<{successor_path(request.path)}>; rel="successor-version", '
                f'<{POLICY_PATH}>; rel="deprecation"'
            )
        return response

    return middleware


def mark_deprecated(result, generator, request, public):
    """drf-spectacular post-processing: every operation of the aliases' document is
    deprecated."""
    if request is not None and version_of(request) == UNVERSIONED:
        for operations in result.get("paths", {}).values():
            for operation in operations.values():
                if isinstance(operation, dict):
                    operation["deprecated"] = True
    return result


class VersionedSchemaGenerator(SchemaGenerator):
    """drf-spectacular's generator on the current version's URL map unless told another (the
    deploy check generates with none: the root map holds every version's paths)."""

    def __init__(self, *args, urlconf=None, **kwargs):
        super().__init__(*args, urlconf=urlconf or URLCONFS[CURRENT], **kwargs)
