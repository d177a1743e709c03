"""The loops in the API: create (flat fields, as a point-list row), read, change, delete; a
point list imported in bulk; a trend attached; a change of parameters recorded; a run started;
the league of a site. Every queryset is limited to the user's sites first (404 elsewhere);
viewers read, engineers also write."""

from __future__ import annotations

from drf_spectacular.types import OpenApiTypes
from drf_spectacular.utils import OpenApiParameter, extend_schema
from rest_framework import parsers, serializers, status, viewsets
from rest_framework.decorators import action
from rest_framework.exceptions import NotFound, ValidationError
from rest_framework.response import Response

from assessment.errors import LoopcheckError
from webapp.api.permissions import SiteRole
from webapp.api.serializers import require_engineer
from webapp.assessments.uploads import UploadError
from webapp.assessments.workflow import WorkflowError
from webapp.integration import identity
from webapp.loops import applied, league, records, schedule, watching
from webapp.loops.models import Loop, LoopTrend, ParameterChange, Trigger
from webapp.sites import access
from webapp.sites.models import Site


class LoopTrendSerializer(serializers.ModelSerializer):
    state = serializers.ReadOnlyField(
        help_text="pending (a worker takes its health figures), done or failed (see error)"
    )

    class Meta:
        model = LoopTrend
        fields = [
            "id",
            "name",
            "original_filename",
            "sha256",
            "start",
            "stop",
            "state",
            "health",
            "error",
            "trend",
            "created_at",
        ]


class ChangeSerializer(serializers.ModelSerializer):
    class Meta:
        model = ParameterChange
        fields = [
            "id",
            "before",
            "after",
            "source",
            "assessment",
            "note",
            "applied_at",
            "recorded_by",
            "created_at",
        ]


class LoopSerializer(serializers.ModelSerializer):
    vendor = serializers.SerializerMethodField()
    assessments = serializers.SerializerMethodField()
    identity = serializers.SerializerMethodField()

    class Meta:
        model = Loop
        fields = [
            "id",
            "site",
            "name",
            "equipment",
            "system_type",
            "system_model",
            "controller",
            "vendor",
            "points",
            "tags",
            "band",
            "every_days",
            "on_new_trend",
            "on_change",
            "assessments",
            "identity",
            "created_at",
        ]

    def get_identity(self, loop) -> dict:
        """Its id, Brick entity, Haystack id and point ids per role (``integration.identity``)."""
        return identity.of_loop(loop)

    def get_vendor(self, loop) -> dict | None:
        return records.vendor(loop.controller)

    def get_assessments(self, loop) -> list[dict]:
        return [
            {
                "assessment": r.assessment_id,
                "trigger": r.trigger,
                "changes": r.changes,
                "created_at": r.created_at,
            }
            for r in loop.runs.all()
        ]


def _flat(data) -> dict:
    """A JSON body as it is; a form's fields with their last value each."""
    if hasattr(data, "dict"):
        return data.dict()
    if not isinstance(data, dict):
        raise ValidationError({"non_field_errors": ["the body must be a JSON object"]})
    return dict(data)


def _site(request, raw):
    try:
        site = access.sites_of(request.user).get(pk=int(raw))
    except (TypeError, ValueError, Site.DoesNotExist):
        raise ValidationError({"site": ["no such site"]}) from None
    return site


class LoopViewSet(viewsets.ModelViewSet):
    """Loops of the user's sites. POST and PATCH take the point list's flat fields (name,
    equipment, system, system_model, controller, kp, ti, td, action, u_min, u_max, y_point,
    y_unit, u_point, u_unit, r_point, r_unit, disturbances, tags, band, every_days) with
    ``site`` on POST; an invalid field is answered 400 with its name."""

    permission_classes = [SiteRole]
    serializer_class = LoopSerializer
    # trends and applied also read (GET): their POST checks the role itself
    write_actions = ("create", "update", "partial_update", "destroy", "assess", "link")
    http_method_names = ["get", "post", "patch", "delete", "head", "options"]

    def get_queryset(self):
        qs = access.visible(Loop.objects.prefetch_related("runs"), self.request.user)
        site = self.request.query_params.get("site")
        if site:
            qs = qs.filter(site_id=site) if site.isdigit() else qs.none()
        return qs

    def get_parsers(self):
        if getattr(self, "action", None) in ("trends", "import_list"):
            return [parsers.MultiPartParser(), parsers.FormParser()]
        return super().get_parsers()

    @extend_schema(request=OpenApiTypes.OBJECT, responses={201: LoopSerializer})
    def create(self, request, *args, **kwargs):
        raw = _flat(request.data)
        site = _site(request, raw.get("site"))
        require_engineer(request.user, site)
        try:
            loop = records.create(raw, site, request.user)
        except records.RecordError as exc:
            raise ValidationError(exc.errors) from None
        return Response(LoopSerializer(loop).data, status=status.HTTP_201_CREATED)

    @extend_schema(request=OpenApiTypes.OBJECT, responses=LoopSerializer)
    def partial_update(self, request, *args, **kwargs):
        loop = self.get_object()
        try:
            records.update(loop, _flat(request.data))
        except records.RecordError as exc:
            raise ValidationError(exc.errors) from None
        return Response(LoopSerializer(loop).data)

    @extend_schema(
        request={"multipart/form-data": OpenApiTypes.OBJECT},
        responses=OpenApiTypes.OBJECT,
        description="A point-list CSV (file, and site): one loop a row; the rows that are not "
        "valid are answered with their line and fields, the others are created.",
    )
    @action(detail=False, methods=["post"], url_path="import")
    def import_list(self, request):
        site = _site(request, request.data.get("site"))
        require_engineer(request.user, site)
        upload = request.FILES.get("file")
        if upload is None:
            raise ValidationError({"file": ["a point-list CSV is required"]})
        try:
            text = upload.read(2 * 1024 * 1024 + 1).decode("utf-8-sig")
        except UnicodeDecodeError:
            raise ValidationError({"file": ["is not UTF-8 text"]}) from None
        created, failed = records.import_point_list(text, site, request.user)
        return Response(
            {"created": LoopSerializer(created, many=True).data, "failed": failed},
            status=status.HTTP_201_CREATED if created and not failed else status.HTTP_200_OK,
        )

    @extend_schema(
        request={"multipart/form-data": OpenApiTypes.OBJECT}, responses={201: LoopTrendSerializer}
    )
    @action(detail=True, methods=["post", "get"])
    def trends(self, request, pk=None):
        """GET: the loop's trends with their health figures; POST (file, optional name): a
        trend CSV stored for the loop (201, state pending); a worker reads it by the loop's
        points and takes its health figures (state done), or says why it cannot (failed)."""
        loop = self.get_object()
        if request.method == "GET":
            return Response(LoopTrendSerializer(loop.trends.all(), many=True).data)
        require_engineer(request.user, loop.site)
        if not request.FILES.get("file"):
            raise ValidationError({"file": ["a trend CSV is required"]})
        try:
            row = watching.attach_upload(
                loop, request.FILES["file"], request.user, name=request.data.get("name", "")
            )
        except UploadError as exc:
            raise ValidationError({"file": [exc.message], "code": exc.code}) from None
        return Response(LoopTrendSerializer(row).data, status=status.HTTP_201_CREATED)

    @extend_schema(request=OpenApiTypes.OBJECT, responses={201: ChangeSerializer})
    @action(detail=True, methods=["post", "get"])
    def applied(self, request, pk=None):
        """GET: the recorded changes; POST {kp, ti, td} or {assessment}, applied_at, source,
        note: record that the loop's parameters were changed in the BMS."""
        loop = self.get_object()
        if request.method == "GET":
            return Response(ChangeSerializer(loop.changes.all(), many=True).data)
        require_engineer(request.user, loop.site)
        try:
            change = applied.record(loop, _flat(request.data), request.user)
        except records.RecordError as exc:
            raise ValidationError(exc.errors) from None
        return Response(ChangeSerializer(change).data, status=status.HTTP_201_CREATED)

    @extend_schema(request=None, responses={201: OpenApiTypes.OBJECT})
    @action(detail=True, methods=["post"])
    def assess(self, request, pk=None):
        """Start a run of the loop: its last config with its current parameters."""
        loop = self.get_object()
        try:
            run = schedule.start_run(loop, Trigger.MANUAL, user=request.user)
        except (LoopcheckError, WorkflowError) as exc:
            raise ValidationError({"detail": getattr(exc, "message", None) or str(exc)}) from None
        return Response({"assessment": run.assessment_id}, status=status.HTTP_201_CREATED)

    @extend_schema(request=OpenApiTypes.OBJECT, responses={201: OpenApiTypes.OBJECT})
    @action(detail=True, methods=["post"])
    def link(self, request, pk=None):
        """{"assessment": id}: an assessment of the site made before becomes the loop's run."""
        loop = self.get_object()
        try:
            run = schedule.link(loop, _flat(request.data).get("assessment"))
        except LoopcheckError as exc:
            raise ValidationError({"assessment": [exc.message]}) from None
        return Response({"assessment": run.assessment_id}, status=status.HTTP_201_CREATED)

    @extend_schema(
        parameters=[
            OpenApiParameter("site", int, required=True),
            OpenApiParameter("equipment", str),
            OpenApiParameter("tag", str),
        ],
        responses=OpenApiTypes.OBJECT,
    )
    @action(detail=False, methods=["get"])
    def league(self, request):
        """Every loop of a site ranked, with the columns of the league page."""
        try:
            site = access.sites_of(request.user).get(pk=int(request.query_params.get("site")))
        except (TypeError, ValueError, Site.DoesNotExist):
            raise NotFound("no such site") from None
        rows = league.league(
            site,
            equipment=request.query_params.get("equipment", ""),
            tag=request.query_params.get("tag", ""),
        )
        return Response(
            {
                "site": site.pk,
                "rule": league.RULE,
                "columns": [k for k, _ in league.COLUMNS],
                "loops": league.table(rows),
                "portfolio": league.portfolio(rows)["sentences"],
            }
        )
