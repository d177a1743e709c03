"""API endpoints. Every queryset is limited to the requesting user's sites first."""

from __future__ import annotations

from django.shortcuts import get_object_or_404
from drf_spectacular.types import OpenApiTypes
from drf_spectacular.utils import OpenApiParameter, extend_schema, extend_schema_view
from rest_framework import mixins, parsers, status, viewsets
from rest_framework.decorators import action
from rest_framework.exceptions import ValidationError
from rest_framework.renderers import JSONRenderer
from rest_framework.response import Response

from webapp.api import serializers as s
from webapp.api.permissions import SiteRole
from webapp.api.renderers import CsvRenderer
from webapp.assessments import results, timeseries, workflow
from webapp.assessments.counts import result_counts
from webapp.assessments.fmus import store_fmu
from webapp.assessments.models import Assessment, ScenarioResult, SeriesFile, SystemModel
from webapp.assessments.series import store_series
from webapp.assessments.sources import series_in_use
from webapp.assessments.uploads import UploadError
from webapp.integration import identity
from webapp.sites import access

FORMAT = OpenApiParameter("format", str, enum=["json", "csv"], description="json (default) or csv")


def wants_csv(request) -> bool:
    renderer = getattr(request, "accepted_renderer", None)
    return renderer is not None and renderer.format == "csv"


def _identified_table(a: Assessment) -> dict:
    """The KPI table of ``a`` with the identity of its loop in columns of their own."""
    header, table = results.kpi_table(a)
    extra = identity.columns(identity.of_assessment(a))
    return {"columns": [*header, *extra], "rows": [[*row, *extra.values()] for row in table]}


class CsvLists:
    """A list answered as CSV holds every row, not one page of them."""

    def paginate_queryset(self, queryset):
        if wants_csv(self.request):
            return None
        return super().paginate_queryset(queryset)

    def page_response(self, page, data):
        return Response(data) if page is None else self.get_paginated_response(data)


class SiteViewSet(CsvLists, viewsets.ReadOnlyModelViewSet):
    """The sites you belong to, with your role."""

    serializer_class = s.SiteSerializer
    write_actions: tuple = ()

    def get_queryset(self):
        return access.sites_of(self.request.user).order_by("name")


class UploadViewSet(
    CsvLists,
    mixins.CreateModelMixin,
    mixins.RetrieveModelMixin,
    mixins.ListModelMixin,
    mixins.DestroyModelMixin,
    viewsets.GenericViewSet,
):
    """Uploaded files of the user's sites: POST multipart/form-data (site, file, optional name
    and description) checks and stores one with ``store``; DELETE unless ``in_use``."""

    permission_classes = [SiteRole]
    parser_classes = [parsers.MultiPartParser, parsers.FormParser]
    write_actions = ("create", "destroy")
    model: type
    in_use_message = ""

    def store(self, *args, **kwargs):
        raise NotImplementedError

    def in_use(self, instance) -> bool:
        raise NotImplementedError

    def get_queryset(self):
        return access.visible(self.model.objects.all(), self.request.user).order_by(
            "-created_at", "-pk"
        )

    def perform_create(self, serializer):
        site = serializer.validated_data["site"]
        s.require_engineer(self.request.user, site)
        try:
            serializer.instance = self.store(
                site,
                serializer.validated_data.get("name", ""),
                serializer.validated_data["file"],
                self.request.user,
                description=serializer.validated_data.get("description", ""),
            )
        except UploadError as exc:
            raise ValidationError({"file": [exc.message], "code": exc.code}) from None

    def perform_destroy(self, instance):
        if self.in_use(instance):
            raise ValidationError({"detail": self.in_use_message})
        instance.file.delete(save=False)
        instance.delete()


class SystemModelViewSet(UploadViewSet):
    """Uploaded FMUs. POST multipart/form-data with site, file and optional name to upload;
    the FMU is checked (size, safe zip, model description, binary for this platform) first."""

    serializer_class = s.SystemModelSerializer
    model = SystemModel
    in_use_message = "assessments use this system model; delete them first"

    def store(self, *args, **kwargs):
        return store_fmu(*args, **kwargs)

    def in_use(self, instance) -> bool:
        return instance.assessments.exists()


class SeriesFileViewSet(UploadViewSet):
    """Uploaded measured series (csv with a header row). POST multipart/form-data with site,
    file and optional name; the file is checked (size, a csv the engine can read) first. A csv
    input function of a config names one by id: {"function": "csv", "series": ID, ...}."""

    serializer_class = s.SeriesFileSerializer
    model = SeriesFile
    in_use_message = "assessments use this series; delete them first"

    def store(self, *args, **kwargs):
        return store_series(*args, **kwargs)

    def in_use(self, instance) -> bool:
        return series_in_use(instance)


@extend_schema_view(
    list=extend_schema(parameters=[OpenApiParameter("site", int), OpenApiParameter("status", str)]),
)
class AssessmentViewSet(CsvLists, viewsets.ModelViewSet):
    """Assessments: create (optionally start), start, cancel, clone; status, results, KPIs and
    time series as JSON or CSV (?format=csv)."""

    permission_classes = [SiteRole]
    write_actions = ("create", "update", "partial_update", "destroy", "start", "cancel", "clone")

    def get_queryset(self):
        qs = access.visible(
            Assessment.objects.select_related("site", "system_model"), self.request.user
        )
        if self.action == "list":
            site = self.request.query_params.get("site")
            state = self.request.query_params.get("status")
            if site and site.isdigit():
                qs = qs.filter(site_id=int(site))
            if state:
                qs = qs.filter(status=state)
            qs = qs.defer("config", "resolved_config", "plan", "summary")
        return qs.order_by("-created_at", "-pk")

    def get_serializer_class(self):
        if self.action == "list":
            return s.AssessmentListSerializer
        if self.action == "retrieve":
            return s.AssessmentDetailSerializer
        return s.AssessmentSerializer

    def list(self, request, *args, **kwargs):
        page = self.paginate_queryset(self.get_queryset())
        items = list(self.get_queryset()) if page is None else page
        context = {**self.get_serializer_context(), "result_counts": result_counts(items)}
        data = s.AssessmentListSerializer(items, many=True, context=context).data
        return self.page_response(page, data)

    def perform_create(self, serializer):
        a = serializer.save(created_by=self.request.user)
        if serializer.validated_data.get("start") or self.request.data.get("start") in (
            True,
            "true",
            "1",
        ):
            workflow.start(a)

    def perform_update(self, serializer):
        if serializer.instance.is_active:
            raise ValidationError(
                {"detail": "a running assessment cannot be changed; cancel or clone it"}
            )
        serializer.save()

    def perform_destroy(self, instance):
        if instance.is_active:
            raise ValidationError({"detail": "cancel the assessment before deleting it"})
        instance.delete()

    def _get(self) -> Assessment:
        return self.get_object()  # 404 for other sites, 403 for viewers on write actions

    @extend_schema(request=None, responses=s.AssessmentDetailSerializer)
    @action(detail=True, methods=["post"])
    def start(self, request, pk=None, format=None):
        """Run the assessment (again); ?resume=1 keeps the scenarios already stored."""
        a = self._get()
        try:
            workflow.start(a, resume=request.query_params.get("resume") in ("1", "true"))
        except workflow.WorkflowError as exc:
            return Response({"detail": str(exc)}, status=status.HTTP_409_CONFLICT)
        a.refresh_from_db()
        return Response(
            s.AssessmentDetailSerializer(a, context=self.get_serializer_context()).data,
            status=status.HTTP_202_ACCEPTED,
        )

    @extend_schema(request=None, responses=s.AssessmentDetailSerializer)
    @action(detail=True, methods=["post"])
    def cancel(self, request, pk=None, format=None):
        """Stop the remaining work; stored scenarios stay."""
        a = self._get()
        if not workflow.cancel(a):
            return Response(
                {"detail": f"nothing to cancel: the assessment is {a.status}"},
                status=status.HTTP_409_CONFLICT,
            )
        a.refresh_from_db()
        return Response(s.AssessmentDetailSerializer(a, context=self.get_serializer_context()).data)

    @extend_schema(request=None, responses=s.AssessmentSerializer)
    @action(detail=True, methods=["post"])
    def clone(self, request, pk=None, format=None):
        """A new draft with the same config and system model."""
        a = self._get()
        copy_ = workflow.clone(a, user=request.user)
        return Response(
            s.AssessmentSerializer(copy_, context=self.get_serializer_context()).data,
            status=status.HTTP_201_CREATED,
        )

    @extend_schema(
        responses=OpenApiTypes.OBJECT,
        parameters=[FORMAT, OpenApiParameter("timeseries", str, enum=["none", "preview", "full"])],
    )
    @action(detail=True, methods=["get"])
    def results(self, request, pk=None, format=None):
        """results.json: config with defaults, every scenario, the summary (and time series on request)."""
        a = self._get()
        if wants_csv(request):  # as CSV: the table of scenarios, as /kpis/ gives it
            return Response(_identified_table(a))
        mode = request.query_params.get("timeseries", "none")
        if mode not in ("none", "preview", "full"):
            raise ValidationError({"timeseries": "none, preview or full"})
        return Response(
            {**results.results_dict(a, trajectories=mode), "loop": identity.of_assessment(a)}
        )

    @extend_schema(responses=s.TableSerializer, parameters=[FORMAT])
    @action(detail=True, methods=["get"])
    def kpis(self, request, pk=None, format=None):
        """One row per scenario: parameters, eta, tested KPIs, optimal PID and its KPIs."""
        return Response(_identified_table(self._get()))

    @extend_schema(responses=s.ScenarioSerializer(many=True), parameters=[FORMAT])
    @action(detail=True, methods=["get"])
    def scenarios(self, request, pk=None, format=None):
        """The scenario results (paginated), without time series."""
        a = self._get()
        qs = results.light_rows(a)
        page = self.paginate_queryset(qs)
        items = list(qs) if page is None else page
        return self.page_response(page, s.ScenarioSerializer(items, many=True).data)

    @extend_schema(responses=s.ScenarioSerializer)
    @action(detail=True, methods=["get"], url_path=r"scenarios/(?P<index>\d+)")
    def scenario(self, request, pk=None, index=None, format=None):
        """One scenario result."""
        a = self._get()
        row = get_object_or_404(results.light_rows(a), index=int(index))
        return Response(s.ScenarioSerializer(row).data)

    @extend_schema(
        responses=OpenApiTypes.OBJECT,
        parameters=[FORMAT, OpenApiParameter("resolution", str, enum=["full", "preview"])],
    )
    @action(
        detail=True,
        methods=["get"],
        url_path=r"scenarios/(?P<index>\d+)/timeseries",
        renderer_classes=[JSONRenderer, CsvRenderer],
    )
    def timeseries(self, request, pk=None, index=None, format=None):
        """The time series of one scenario, tested and optimal runs; CSV has one column per series."""
        a = self._get()
        row = get_object_or_404(ScenarioResult.objects.filter(assessment=a), index=int(index))
        if request.accepted_renderer.format == "csv":
            header, table = results.timeseries_table(row)
            return Response({"columns": header, "rows": table})
        if request.query_params.get("resolution") == "preview":
            runs = timeseries.unpack_preview(row.preview)
        else:
            runs = timeseries.as_lists(timeseries.unpack(row.timeseries))
        return Response({"index": row.index, **runs})
