"""The live-controller endpoints: an external controller drives one scenario's tested run.

Authenticated by the session's own token (``Authorization: Bearer <token>``), not by a user:
a gateway gets the token of the sessions it is to run, nothing else. One round trip per step:
``POST /api/live/<id>/step/`` with ``{"step": k, "u": value}`` answers with the observation of
step k + 1 (or how the session ended). The views talk to the channel store only (no database
query on the way of a step) and pass the observation JSON on as the loop wrote it.
"""

from __future__ import annotations

import hmac
import json
import math

from django.http import Http404, HttpResponse
from django.shortcuts import get_object_or_404
from drf_spectacular.extensions import OpenApiAuthenticationExtension
from drf_spectacular.types import OpenApiTypes
from drf_spectacular.utils import (
    OpenApiExample,
    OpenApiParameter,
    OpenApiResponse,
    extend_schema,
    extend_schema_view,
)
from rest_framework import serializers, status, viewsets
from rest_framework.authentication import BaseAuthentication, get_authorization_header
from rest_framework.decorators import action
from rest_framework.exceptions import AuthenticationFailed
from rest_framework.parsers import JSONParser
from rest_framework.renderers import JSONRenderer
from rest_framework.response import Response
from rest_framework.views import APIView

from assessment.loop import live
from webapp.api.permissions import SiteRole
from webapp.live import flow as liveflow
from webapp.live import launch
from webapp.live import store as livestore
from webapp.live.models import LIVE_ACTIVE, LiveSession
from webapp.sites import access

#: Seconds a step call waits for the next observation beyond the pacing's own delay.
REPLY_MARGIN_S = 10.0
JSON = "application/json"


class SessionToken:
    """The credentials of a live-controller request: the bearer token (not a user)."""

    is_authenticated = True

    def __init__(self, token: str):
        self.token = token


class SessionTokenAuthentication(BaseAuthentication):
    """``Authorization: Bearer <session token>``; the view checks it against the session."""

    def authenticate(self, request):
        header = get_authorization_header(request).split()
        if not header or header[0].lower() != b"bearer":
            return None
        if len(header) != 2:
            raise AuthenticationFailed("the Authorization header is 'Bearer <session token>'")
        return (SessionToken(header[1].decode("latin-1")), None)

    def authenticate_header(self, request) -> str:
        return 'Bearer realm="live session"'


class SessionTokenScheme(OpenApiAuthenticationExtension):
    target_class = "webapp.live.api.SessionTokenAuthentication"
    name = "sessionToken"

    def get_security_definition(self, auto_schema):
        return {
            "type": "http",
            "scheme": "bearer",
            "description": "The token of one live session (GET /api/live-sessions/ lists them).",
        }


# --------------------------------------------------------------------------- documents


class ZSerializer(serializers.DictField):
    child = serializers.FloatField()


class ObservationSerializer(serializers.Serializer):
    """The loop at one step, or (state done, timed_out, failed, cancelled) how it ended."""

    session = serializers.IntegerField()
    attempt = serializers.IntegerField()
    scenario = serializers.IntegerField(help_text="The scenario index.")
    n_steps = serializers.IntegerField(help_text="Exchanges of the run: steps 0 .. n_steps-1.")
    state = serializers.ChoiceField(choices=live.STATES)
    step = serializers.IntegerField(help_text="The step to answer (after the end: steps done).")
    t = serializers.FloatField(required=False, help_text="Simulated time (s).")
    y = serializers.FloatField(required=False, help_text="The measurement (SI units, e.g. K).")
    r = serializers.FloatField(required=False, help_text="The setpoint.")
    z = ZSerializer(required=False, help_text="Disturbances by name.")
    u_prev = serializers.FloatField(required=False, help_text="Output applied until now (%).")
    deadline_s = serializers.FloatField(required=False, help_text="Seconds left to answer.")
    error = serializers.JSONField(required=False, allow_null=True)
    kpis = serializers.DictField(child=serializers.FloatField(allow_null=True), required=False)


class StepSerializer(serializers.Serializer):
    step = serializers.IntegerField(
        help_text="The step this output answers (from the observation)."
    )
    u = serializers.FloatField(help_text="The controller output (%), finite, within u_min..u_max.")


class ErrorSerializer(serializers.Serializer):
    code = serializers.CharField()
    detail = serializers.CharField()
    state = serializers.CharField(required=False)
    expected_step = serializers.IntegerField(required=False, allow_null=True)


class StatusSerializer(serializers.Serializer):
    session = serializers.IntegerField()
    assessment = serializers.IntegerField()
    scenario = serializers.IntegerField()
    attempt = serializers.IntegerField()
    state = serializers.ChoiceField(choices=live.STATES)
    step = serializers.IntegerField(help_text="Exchanges finished.")
    n_steps = serializers.IntegerField(allow_null=True)
    error = serializers.JSONField(allow_null=True)
    info = serializers.JSONField(
        allow_null=True,
        help_text="h, t0, u_min, u_max, action, step_timeout, connect_timeout, pacing, start "
        "{r, y, u} (the bumpless start point), z (disturbance names), first_step.",
    )


class TrajectorySerializer(serializers.Serializer):
    columns = serializers.ListField(child=serializers.CharField())
    rows = serializers.ListField(child=serializers.ListField())
    next = serializers.IntegerField(help_text="Pass as ?since= to get only newer rows.")


ERRORS = {
    400: OpenApiResponse(ErrorSerializer, description="Malformed body."),
    401: OpenApiResponse(ErrorSerializer, description="Missing or wrong session token."),
    404: OpenApiResponse(ErrorSerializer, description="No such session."),
    409: OpenApiResponse(
        ErrorSerializer,
        description="Out of order, repeated or late: the step is not the one awaiting u, or "
        "the session takes no u in its state (queued, done, timed_out, failed, cancelled).",
    ),
    422: OpenApiResponse(ErrorSerializer, description="u is not finite or outside the limits."),
}


def _error(status: int, code: str, detail: str, **extra) -> HttpResponse:
    body = {"code": code, "detail": detail, **extra}
    response = HttpResponse(json.dumps(body), status=status, content_type=JSON)
    if status == 401:
        response["WWW-Authenticate"] = 'Bearer realm="live session"'
    return response


_STATE_WORDS = {
    live.QUEUED: "the simulation has not started yet (it waits for a worker); try again shortly",
    live.DONE: "the session is done",
    live.TIMED_OUT: "the session timed out",
    live.FAILED: "the session failed",
    live.CANCELLED: "the session was cancelled",
}


def _state_error(state: str, snapshot: dict | None) -> HttpResponse:
    detail = _STATE_WORDS.get(state, f"the session is {state}")
    error = None
    if snapshot and snapshot.get("error") and snapshot["error"] != "null":
        error = json.loads(snapshot["error"])
        detail += f": {error.get('message')}"
    response = _error(409, f"session_{state}", detail, state=state, error=error)
    if state == live.QUEUED:
        response["Retry-After"] = "1"
    return response


class LiveView(APIView):
    """Common part: the session token, checked against the store (or the database)."""

    authentication_classes = [SessionTokenAuthentication]
    permission_classes: list = []
    throttle_classes: list = []
    renderer_classes = [JSONRenderer]
    parser_classes = [JSONParser]

    #: Methods answered without DRF's request wrapping (it costs ~0.15 ms a call, 7 % of a
    #: step's round trip): they read the header and the body themselves.
    fast_methods: tuple[str, ...] = ()

    def dispatch(self, request, *args, **kwargs):
        method = request.method.lower()
        if method not in self.fast_methods:
            return super().dispatch(request, *args, **kwargs)
        self.args, self.kwargs, self.request = args, kwargs, request
        try:
            return getattr(self, method)(request, *args, **kwargs)
        except Http404:
            return _error(404, "not_found", f"there is no live session {kwargs.get('sid')}")

    def token(self, request) -> str | None:
        """The bearer token of the request, or None."""
        kind, _, value = request.META.get("HTTP_AUTHORIZATION", "").partition(" ")
        value = value.strip()
        if kind.lower() != "bearer" or not value or " " in value:
            return None
        return value

    def check_token(self, request, sid: int) -> tuple[dict | None, HttpResponse | None]:
        """The store's snapshot of the session (None when only the database knows it) or an
        error response."""
        token = self.token(request)
        if token is None:
            return None, _error(401, "token_missing", "send 'Authorization: Bearer <token>'")
        snapshot = livestore.store().peek(sid)
        if snapshot is not None:
            if hmac.compare_digest(snapshot.get("token", ""), livestore.token_hash(token)):
                return snapshot, None
            return None, _error(401, "token_wrong", "this is not the token of the session")
        session = LiveSession.objects.filter(pk=sid).only("token").first()
        if session is None:
            return None, _error(404, "not_found", f"there is no live session {sid}")
        if not hmac.compare_digest(session.token, token):
            return None, _error(401, "token_wrong", "this is not the token of the session")
        return None, None


@extend_schema(tags=["live"])
class LiveStatusView(LiveView):
    @extend_schema(
        operation_id="live_status",
        responses={200: StatusSerializer, 401: ERRORS[401], 404: ERRORS[404]},
    )
    def get(self, request, sid: int):
        """The session's state (queued, waiting for the controller, running, done, timed_out,
        failed, cancelled), steps done, the reason if it ended badly, and its facts."""
        snapshot, err = self.check_token(request, sid)
        if err is not None:
            return err
        session = get_object_or_404(LiveSession, pk=sid)
        body = liveflow.status_of(session)
        return HttpResponse(json.dumps(body), content_type=JSON)


@extend_schema(tags=["live"])
class LiveObservationView(LiveView):
    fast_methods = ("get",)

    @extend_schema(
        operation_id="live_observation",
        responses={200: ObservationSerializer, 401: ERRORS[401], 409: ERRORS[409]},
    )
    def get(self, request, sid: int):
        """The current observation: the step awaiting u, with t, y, r, z; after the end, how
        the session ended (state and KPIs). 409 while the simulation has not started."""
        snapshot, err = self.check_token(request, sid)
        if err is not None:
            return err
        if snapshot is None or not snapshot.get("obs"):
            state = snapshot.get("state") if snapshot else None
            if state is None:
                session = get_object_or_404(LiveSession, pk=sid)
                state = liveflow.status_of(session)["state"]
            return _state_error(state, snapshot)
        return HttpResponse(snapshot["obs"], content_type=JSON)


def _not_number(value) -> bool:
    return isinstance(value, bool) or not isinstance(value, int | float)


@extend_schema(tags=["live"])
class LiveStepView(LiveView):
    fast_methods = ("post",)

    @extend_schema(
        operation_id="live_step",
        request=StepSerializer,
        responses={
            200: ObservationSerializer,
            202: OpenApiResponse(
                ObservationSerializer,
                description="u accepted; the next observation was not ready in time: GET it.",
            ),
            **ERRORS,
        },
        examples=[OpenApiExample("answer step 0", value={"step": 0, "u": 42.5})],
    )
    def post(self, request, sid: int):
        """Send u for the step awaiting it; the answer is the next observation (or the end).

        ``step`` must be the step of the current observation: an older one (repeated or
        answered already), a later one or one after the session ended gets 409 and changes
        nothing; u must be finite and within the session's limits (422)."""
        token = self.token(request)
        if token is None:
            return _error(401, "token_missing", "send 'Authorization: Bearer <token>'")
        answer = _step_answer(request.body)
        if isinstance(answer, HttpResponse):
            return answer
        step, u = answer
        store = livestore.store()
        verdict = store.submit(sid, token, step, u)
        if verdict.code != "ok":
            return self._refused(request, sid, step, u, verdict, store)
        reply = store.wait_reply(sid, verdict.attempt, step, REPLY_MARGIN_S)
        if reply is None:
            # Wall-clock pacing or a slow model: keep waiting would block a server thread.
            pacing_wait = _pacing_wait(store.snapshot(sid))
            if pacing_wait > 0:
                reply = store.wait_reply(sid, verdict.attempt, step, pacing_wait)
        if reply is None:
            return _error(
                202,
                "pending",
                f"u for step {step} was accepted; the next observation is not ready yet: "
                "GET the observation",
                state=live.RUNNING,
            )
        return HttpResponse(reply, content_type=JSON)

    def _refused(self, request, sid, step, u, verdict, store) -> HttpResponse:
        if verdict.code == "missing":
            _, err = self.check_token(request, sid)
            if err is not None:
                return err
            session = get_object_or_404(LiveSession, pk=sid)
            return _state_error(liveflow.status_of(session)["state"], None)
        if verdict.code == "token":
            return _error(401, "token_wrong", "this is not the token of the session")
        if verdict.code == "state":
            return _state_error(verdict.state, store.snapshot(sid))
        if verdict.code == "range":
            lo, hi = verdict.limits
            return _error(
                422,
                "u_out_of_range",
                f"u = {u!r} lies outside the output limits {lo:g}..{hi:g} %",
            )
        expected = verdict.expected
        if expected is None or expected < 0:
            detail = (
                f"step {step} cannot be answered now: the answer to the last step is being "
                "simulated; GET the observation for the step awaiting u"
            )
            code = "step_answered"
        elif step < expected:
            detail = f"step {step} was answered already; the step awaiting u is {expected}"
            code = "step_answered"
        else:
            detail = f"step {step} is ahead: the step awaiting u is {expected}"
            code = "step_ahead"
        return _error(409, code, detail, state=verdict.state, expected_step=expected)


def _step_answer(raw: bytes) -> tuple[int, float] | HttpResponse:
    """The step and u of a step call's body, or the error response that names what is wrong."""
    try:
        body = json.loads(raw or b"null", parse_constant=lambda c: float(c))
    except (ValueError, UnicodeDecodeError) as exc:
        return _error(400, "bad_json", f"the body is not JSON: {exc}")
    if not isinstance(body, dict):
        return _error(400, "bad_body", 'send a JSON object {"step": k, "u": value}')
    step, u = body.get("step"), body.get("u")
    unknown = sorted(set(body) - {"step", "u"})
    if unknown:
        return _error(400, "bad_body", f"unknown key(s) {', '.join(unknown)}: send step and u")
    if isinstance(step, bool) or not isinstance(step, int):
        return _error(400, "bad_step", f"step must be a whole number, not {step!r}")
    if u is None or _not_number(u):
        return _error(400, "bad_u", f"u must be a number (percent), not {u!r}")
    u = float(u)
    if not math.isfinite(u):
        return _error(422, "u_not_finite", f"u must be a finite number, not {u!r}")
    return step, u


def _pacing_wait(snapshot: dict | None) -> float:
    """Seconds the loop may hold the next observation back for wall-clock pacing."""
    try:
        info = json.loads((snapshot or {}).get("info") or "null") or {}
    except ValueError:
        return 0.0
    pacing = info.get("pacing")
    return float(info.get("h", 0.0)) / float(pacing) if pacing else 0.0


@extend_schema(tags=["live"])
class LiveStopView(LiveView):
    @extend_schema(
        operation_id="live_stop",
        request=None,
        responses={202: StatusSerializer, 401: ERRORS[401], 409: ERRORS[409]},
    )
    def post(self, request, sid: int):
        """End the session now (the controller's side); it fails with code live_stopped and
        can be resumed or restarted by an engineer."""
        snapshot, err = self.check_token(request, sid)
        if err is not None:
            return err
        store = livestore.store()
        result = store.control(sid, "stop", token=self.token(request), message="")
        if result != "ok":
            return _state_error(result, store.snapshot(sid))
        session = get_object_or_404(LiveSession, pk=sid)
        body = liveflow.status_of(session)
        return HttpResponse(json.dumps(body), status=202, content_type=JSON)


ROW_COLUMNS = ["step", "t", "y", "r", "u", "z"]


def trajectory_body(session: LiveSession, since: int) -> dict:
    """Finished exchanges from row ``since``: the store's while an attempt runs, else the
    database copy."""
    if session.state in LIVE_ACTIVE:
        rows = livestore.store().rows(session.pk, since)
    else:
        rows = liveflow.trajectory_rows(session)[since:]
    return {"columns": ROW_COLUMNS, "rows": rows, "next": since + len(rows)}


@extend_schema(tags=["live"])
class LiveTrajectoryView(LiveView):
    @extend_schema(
        operation_id="live_trajectory",
        parameters=[OpenApiParameter("since", OpenApiTypes.INT, description="first row")],
        responses={200: TrajectorySerializer, 401: ERRORS[401]},
    )
    def get(self, request, sid: int):
        """The exchanges finished so far, rows [step, t, y, r, u, {z}]: a controller that
        reconnects replays them to rebuild its own state."""
        _, err = self.check_token(request, sid)
        if err is not None:
            return err
        session = get_object_or_404(LiveSession, pk=sid)
        since = request.query_params.get("since", "0")
        since = int(since) if since.isdigit() else 0
        return HttpResponse(json.dumps(trajectory_body(session, since)), content_type=JSON)


# --------------------------------------------------------------------------- the user's side


class LiveSessionSerializer(serializers.ModelSerializer):
    """A live session as its engineers see it: the token (engineers only) and the URLs the
    controller calls; state and step as the channel shows them now."""

    live = serializers.SerializerMethodField()
    token = serializers.SerializerMethodField()
    urls = serializers.SerializerMethodField()

    class Meta:
        model = LiveSession
        fields = [
            "id",
            "assessment",
            "index",
            "attempt",
            "token",
            "live",
            "urls",
            "created_at",
            "started_at",
            "finished_at",
        ]

    def get_live(self, s) -> StatusSerializer:
        return liveflow.status_of(s)

    def get_token(self, s) -> str | None:
        request = self.context["request"]
        return s.token if access.can_edit(request.user, s.assessment.site_id) else None

    def get_urls(self, s) -> dict[str, str]:
        request = self.context["request"]
        base = request.build_absolute_uri(f"/api/live/{s.pk}/")
        return {
            "status": base,
            "observation": base + "observation/",
            "step": base + "step/",
            "trajectory": base + "trajectory/",
            "stop": base + "stop/",
        }


@extend_schema_view(
    list=extend_schema(parameters=[OpenApiParameter("assessment", int)]),
)
@extend_schema(tags=["live"])
class LiveSessionViewSet(viewsets.ReadOnlyModelViewSet):
    """The live sessions of your assessments (one per scenario of an external controller):
    their tokens and URLs for the controller; resume or restart one that ended badly."""

    serializer_class = LiveSessionSerializer
    permission_classes = [SiteRole]
    write_actions = ("resume", "restart")

    def get_queryset(self):
        qs = LiveSession.objects.select_related("assessment").filter(
            assessment__site__in=access.sites_of(self.request.user)
        )
        assessment = self.request.query_params.get("assessment")
        if assessment and assessment.isdigit():
            qs = qs.filter(assessment_id=int(assessment))
        return qs.order_by("assessment_id", "index")

    def _again(self, request, *, resume: bool):
        s = self.get_object()
        try:
            s = launch.restart(s, resume=resume)
        except liveflow.LiveFlowError as exc:
            return Response({"detail": str(exc)}, status=status.HTTP_409_CONFLICT)
        return Response(
            LiveSessionSerializer(s, context=self.get_serializer_context()).data,
            status=status.HTTP_202_ACCEPTED,
        )

    @extend_schema(request=None, responses=LiveSessionSerializer)
    @action(detail=True, methods=["post"])
    def resume(self, request, pk=None, format=None):
        """Continue an ended session at the step where it stopped (a new attempt replays the
        outputs received so far)."""
        return self._again(request, resume=True)

    @extend_schema(request=None, responses=LiveSessionSerializer)
    @action(detail=True, methods=["post"])
    def restart(self, request, pk=None, format=None):
        """Run an ended session again from step 0."""
        return self._again(request, resume=False)
