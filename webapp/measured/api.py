"""API endpoints of the measured data: trends (upload, mapping, steps with KPIs and
before/after), calibrations (start, progress, result) and model versions. Every queryset is
limited to the requesting user's sites first; viewers read, engineers also write."""

from __future__ import annotations

from drf_spectacular.types import OpenApiTypes
from drf_spectacular.utils import extend_schema
from rest_framework import mixins, parsers, status, viewsets
from rest_framework.decorators import action
from rest_framework.exceptions import ValidationError
from rest_framework.response import Response

from assessment.errors import LoopcheckError
from webapp.api.permissions import SiteRole
from webapp.api.serializers import require_engineer
from webapp.assessments.models import SystemModel
from webapp.assessments.uploads import UploadError
from webapp.measured import calibrations, replays, steps, trendfile
from webapp.measured import serializers as s
from webapp.measured.models import Calibration, CalibrationStatus, Trend
from webapp.sites import access


def _message(exc) -> str:
    return getattr(exc, "message", None) or str(exc)


class TrendViewSet(
    mixins.CreateModelMixin,
    mixins.RetrieveModelMixin,
    mixins.ListModelMixin,
    mixins.DestroyModelMixin,
    viewsets.GenericViewSet,
):
    """Trend logs. POST multipart/form-data (site, system_model, file, optional name,
    timezone, time_column, step, max_gap, change_of_value, separator, decimal, order,
    duplicates, temperature_unit: default the site's) reads the file and stores it; a
    file that cannot be read is refused with one message naming the line and column."""

    permission_classes = [SiteRole]
    serializer_class = s.TrendSerializer
    write_actions = ("create", "destroy", "mapping")

    def get_queryset(self):
        return access.visible(Trend.objects.select_related("system_model"), self.request.user)

    def get_parsers(self):
        if getattr(self, "action", None) == "create":
            return [parsers.MultiPartParser(), parsers.FormParser()]
        return super().get_parsers()

    @extend_schema(request=s.TrendUploadSerializer, responses={201: s.TrendSerializer})
    def create(self, request, *args, **kwargs):
        upload = s.TrendUploadSerializer(data=request.data, context={"request": request})
        upload.is_valid(raise_exception=True)
        d = upload.validated_data
        require_engineer(request.user, d["site"])
        if d["system_model"].site_id != d["site"].pk:
            raise ValidationError({"system_model": ["not a system model of this site"]})
        if "temperature_unit" not in d:  # the site's default, as the upload page proposes
            d = {**d, "temperature_unit": d["site"].temperature_unit}
        try:
            options = trendfile.options_of(d)
            trend = trendfile.store_trend(
                d["site"],
                d["system_model"],
                d.get("name", ""),
                d["file"],
                request.user,
                options=options,
            )
        except UploadError as exc:
            raise ValidationError({"file": [exc.message], "code": exc.code}) from None
        except ValueError as exc:
            raise ValidationError({"detail": str(exc)}) from None
        return Response(s.TrendSerializer(trend).data, status=status.HTTP_201_CREATED)

    @extend_schema(request=s.MappingSerializer, responses=s.TrendSerializer)
    @action(detail=True, methods=["put"])
    def mapping(self, request, pk=None):
        """Map the trend's points to FMU variables ({point: {variable, unit in the file}})."""
        trend = self.get_object()
        body = s.MappingSerializer(data=request.data)
        body.is_valid(raise_exception=True)
        mapping = {p: dict(m) for p, m in body.validated_data["mapping"].items()}
        issues = trendfile.set_mapping(trend, mapping)
        if issues:
            raise ValidationError({"mapping": issues})
        return Response(s.TrendSerializer(trend).data)

    @extend_schema(
        parameters=[s.StepsQuerySerializer],
        responses=s.StepsSerializer,
        description=f"Steps and KPIs, a page of at most {steps.MAX_STEPS} (limit, offset; "
        "count is how many the trend has, next_offset the next page's offset or null).",
    )
    @action(detail=True, methods=["get"])
    def steps(self, request, pk=None):
        """The measured setpoint steps of the loop (r, y, u) with their KPIs; with
        ?compare=ID (another trend of the same FMU) the improvement of every KPI."""
        trend = self.get_object()
        q = s.StepsQuerySerializer(data=request.query_params)
        q.is_valid(raise_exception=True)
        limit, offset = q.validated_data["limit"], q.validated_data["offset"]
        try:
            loop = steps.loop_of(trend, q.validated_data)
            page = steps.steps_page(trend, loop, offset=offset, limit=limit)
            comparison = None
            if "compare" in q.validated_data:
                other = (
                    self.get_queryset()
                    .filter(
                        pk=q.validated_data["compare"],
                        system_model__sha256=trend.system_model.sha256,
                    )
                    .first()
                )
                if other is None:
                    raise ValidationError({"compare": ["no trend of the same FMU with this id"]})
                most = steps.MAX_COMPARED
                before = steps.measured_steps(trend, loop, limit=most)[1]
                unit = before[0]["unit"] if before else None
                after = steps.measured_steps(other, loop, limit=most, unit=unit)[1]
                comparison = steps.before_after(before, after)
        except (ValueError, LoopcheckError) as exc:
            raise ValidationError({"detail": _message(exc)}) from None
        following = offset + limit if offset + limit < page.total else None
        return Response(
            {
                "loop": loop,
                "count": page.total,
                "offset": offset,
                "limit": limit,
                "next_offset": following,
                "steps": page.steps,
                "comparison": comparison,
            }
        )

    @extend_schema(
        parameters=[s.ReplayQuerySerializer],
        responses={200: s.ReplaySerializer, 202: s.ReplayRunningSerializer},
        description="One measured step replayed on the trend's model by a worker: 202 (with "
        "Retry-After) while it runs, then the same request gives the replay (200), or 400 with "
        "the reason it failed (e.g. the FMU crashed or hung).",
    )
    @action(detail=True, methods=["get"])
    def replay(self, request, pk=None):
        """Step number ``step`` of the loop (as in steps/) replayed on the trend's FMU and model
        version with the controller the plant ran with (kp, ti, td) in the loop of a bundled
        system type; the trend's mapped FMU inputs are fed as measured. The simulated response
        beside the measured one, the NRMSE of y and the KPIs of both; nothing is stored."""
        trend = self.get_object()
        q = s.ReplayQuerySerializer(data=request.query_params)
        q.is_valid(raise_exception=True)
        try:
            loop = steps.loop_of(trend, q.validated_data)
            controller = steps.controller_of(q.validated_data)
            n = q.validated_data["step"]
            steps.step_at(  # the step exists and can be replayed
                steps.steps_page(trend, loop, offset=max(n, 0), limit=1), n
            )
        except (ValueError, trendfile.TrendError, LoopcheckError) as exc:
            raise ValidationError({"detail": _message(exc)}) from None
        # A worker simulates, never this process: 202 until it has, then the same GET gives it.
        outcome = replays.ask(trend, loop, controller, n)
        if outcome["state"] == replays.RUNNING:
            return Response(
                {"status": "running", "detail": "a worker replays the step; ask again"},
                status=status.HTTP_202_ACCEPTED,
                headers={"Retry-After": "2"},
            )
        if outcome["state"] == replays.FAILED:
            raise ValidationError({"detail": outcome["error"]})
        return Response(outcome["result"])


class CalibrationViewSet(
    mixins.CreateModelMixin,
    mixins.RetrieveModelMixin,
    mixins.ListModelMixin,
    viewsets.GenericViewSet,
):
    """Calibrations. POST {trend, name, request} checks the request against the trend and
    its FMU (every issue at its JSON pointer) and queues it; progress/ polls it, result/ is the
    calibration's results document, version/ stores the calibrated model as a model version,
    cancel/ stops a queued or running one."""

    permission_classes = [SiteRole]
    serializer_class = s.CalibrationSerializer
    write_actions = ("create", "version", "cancel")

    def get_queryset(self):
        return access.visible(
            Calibration.objects.select_related("trend__system_model"), self.request.user
        )

    def perform_create(self, serializer):
        trend = serializer.validated_data["trend"]
        require_engineer(self.request.user, trend.site_id)
        request = serializer.validated_data["request"]
        if not isinstance(request, dict):
            raise ValidationError({"request": ["must be an object"]})
        issues = calibrations.check(trend, request)
        if issues:
            raise ValidationError({"request": [i.to_dict() for i in issues]})
        serializer.instance = calibrations.start(
            trend, request, self.request.user, name=serializer.validated_data.get("name", "")
        )

    @extend_schema(responses=s.CalibrationProgressSerializer)
    @action(detail=True, methods=["get"])
    def progress(self, request, pk=None):
        c = self.get_object()
        return Response(
            {
                "id": c.pk,
                "status": c.status,
                "error": c.error,
                "phase": None,
                "percent": 0.0,
                **c.progress,
            }
        )

    @extend_schema(
        responses=OpenApiTypes.OBJECT,
        description="The results document: parameters with standard errors and identifiability, "
        "NRMSE on calibration and validation data, stages with screening and uncertainty.",
    )
    @action(detail=True, methods=["get"])
    def result(self, request, pk=None):
        c = self.get_object()
        if c.status != CalibrationStatus.DONE:
            return Response(
                {"detail": f"the calibration is {c.status}", "error": c.error},
                status=status.HTTP_409_CONFLICT,
            )
        return Response(
            {
                **c.result,
                "recovery": calibrations.recovery(c.result),
                "screening_ranking": calibrations.screening(c.result),
            }
        )

    @extend_schema(request=None, responses={200: s.CalibrationSerializer})
    @action(detail=True, methods=["post"])
    def cancel(self, request, pk=None):
        """Cancel a queued or running calibration (409 when it is not)."""
        c = self.get_object()
        require_engineer(request.user, c.site_id)
        if not calibrations.cancel(c):
            return Response(
                {"detail": f"calibration {c.pk} is {c.status}: nothing to cancel"},
                status=status.HTTP_409_CONFLICT,
            )
        c.refresh_from_db()
        return Response(s.CalibrationSerializer(c, context={"request": request}).data)

    @extend_schema(request=None, responses={201: s.ModelVersionSerializer})
    @action(detail=True, methods=["post"])
    def version(self, request, pk=None):
        c = self.get_object()
        try:
            version = calibrations.store_version(c, request.user)
        except ValueError as exc:
            return Response({"detail": str(exc)}, status=status.HTTP_409_CONFLICT)
        return Response(s.ModelVersionSerializer(version).data, status=status.HTTP_201_CREATED)


class ModelVersionViewSet(viewsets.ReadOnlyModelViewSet):
    """Calibrated versions of the sites' system models (the same FMU with parameter values):
    version number, parent, the calibration that made it. An assessment runs on one by
    naming it as its system_model."""

    serializer_class = s.ModelVersionSerializer
    write_actions: tuple = ()
    permission_classes = [SiteRole]

    def get_queryset(self):
        versions = SystemModel.objects.filter(parent__isnull=False)
        return access.visible(
            versions.select_related("made_by_calibration"), self.request.user
        ).order_by("-created_at", "-pk")
