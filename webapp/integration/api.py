"""The integration in the API: a site's webhook endpoints (the secret shown once, when one is
made), their deliveries with every attempt and a manual redelivery; the import of a site's
loops from a Brick model or a Haystack export; the export of its loops and their latest
results as Brick (Turtle) or Haystack (JSON). Every queryset is limited to the user's sites
first (404 elsewhere); viewers read, engineers also write."""

from __future__ import annotations

from django.http import HttpResponse
from drf_spectacular.types import OpenApiTypes
from drf_spectacular.utils import OpenApiParameter, OpenApiResponse, extend_schema
from rest_framework import mixins, parsers, serializers, status, viewsets
from rest_framework.decorators import action
from rest_framework.exceptions import NotFound, ValidationError
from rest_framework.response import Response
from rest_framework.views import APIView

from assessment.errors import LoopcheckError
from webapp.api.permissions import SiteRole
from webapp.api.serializers import SiteField, require_engineer
from webapp.integration import delivery, events, exports, imports, outbound
from webapp.integration.models import Delivery, Event, WebhookEndpoint
from webapp.loops.records import RecordError
from webapp.sites import access
from webapp.sites.models import Site


class EndpointSerializer(serializers.ModelSerializer):
    site = SiteField()
    events = serializers.ListField(
        child=serializers.ChoiceField(choices=Event.choices), min_length=1, max_length=10
    )

    class Meta:
        model = WebhookEndpoint
        fields = [
            "id",
            "site",
            "url",
            "events",
            "description",
            "active",
            "disabled_reason",
            "failures_in_a_row",
            "created_at",
        ]
        read_only_fields = ["disabled_reason", "failures_in_a_row", "created_at"]

    def validate_url(self, value: str) -> str:
        try:
            outbound.check(value)
        except outbound.RefusedURL as exc:
            raise serializers.ValidationError(str(exc)) from None
        return value

    def validate_events(self, value: list[str]) -> list[str]:
        return sorted(set(value))


class NewEndpointSerializer(EndpointSerializer):
    """The answer to a new endpoint: with its signing secret, shown this once."""

    secret = serializers.CharField(read_only=True)

    class Meta(EndpointSerializer.Meta):
        fields = [*EndpointSerializer.Meta.fields, "secret"]


class DeliverySerializer(serializers.ModelSerializer):
    class Meta:
        model = Delivery
        fields = [
            "id",
            "endpoint",
            "event",
            "msg_id",
            "status",
            "attempts",
            "last_status_code",
            "last_error",
            "created_at",
            "finished_at",
        ]


class DeliveryDetailSerializer(DeliverySerializer):
    body = serializers.JSONField(source="body_json", read_only=True)

    class Meta(DeliverySerializer.Meta):
        fields = [*DeliverySerializer.Meta.fields, "body"]


@extend_schema(parameters=[OpenApiParameter("site", int)])
class WebhookEndpointViewSet(viewsets.ModelViewSet):
    """The webhook endpoints of the user's sites: POST {site, url, events, description} (an
    engineer of the site; the answer holds the signing secret, shown this once); PATCH url,
    events, description or active (true enables a disabled endpoint again)."""

    permission_classes = [SiteRole]
    serializer_class = EndpointSerializer
    write_actions = ("create", "update", "partial_update", "destroy")
    http_method_names = ["get", "post", "patch", "delete", "head", "options"]

    def get_queryset(self):
        qs = access.visible(WebhookEndpoint.objects.all(), self.request.user)
        site = self.request.query_params.get("site")
        if site:
            qs = qs.filter(site_id=site) if site.isdigit() else qs.none()
        return qs.order_by("pk")

    @extend_schema(request=EndpointSerializer, responses={201: NewEndpointSerializer})
    def create(self, request, *args, **kwargs):
        serializer = EndpointSerializer(data=request.data, context=self.get_serializer_context())
        serializer.is_valid(raise_exception=True)
        require_engineer(request.user, serializer.validated_data["site"])
        endpoint = serializer.save(created_by=request.user, secret=events.new_secret())
        return Response(NewEndpointSerializer(endpoint).data, status=status.HTTP_201_CREATED)

    def perform_update(self, serializer):
        if serializer.validated_data.get("active"):
            serializer.save(disabled_reason="", failures_in_a_row=0)
        else:
            serializer.save()


@extend_schema(parameters=[OpenApiParameter("endpoint", int)])
class DeliveryViewSet(mixins.ListModelMixin, mixins.RetrieveModelMixin, viewsets.GenericViewSet):
    """The delivery log: each event sent to an endpoint with its status and every attempt
    (time, answer, error); ?endpoint=ID for one endpoint's. POST .../redeliver/ sends one again
    (an engineer of its site; the endpoint must be active)."""

    permission_classes = [SiteRole]
    write_actions = ("redeliver",)

    def get_serializer_class(self):
        return DeliverySerializer if self.action == "list" else DeliveryDetailSerializer

    def get_queryset(self):
        sites = access.sites_of(self.request.user)
        qs = Delivery.objects.select_related("endpoint").filter(endpoint__site__in=sites)
        endpoint = self.request.query_params.get("endpoint")
        if endpoint:
            qs = qs.filter(endpoint_id=endpoint) if endpoint.isdigit() else qs.none()
        return qs.order_by("-created_at", "-pk")

    @extend_schema(
        request=None,
        responses={202: DeliveryDetailSerializer, 409: OpenApiTypes.OBJECT},
    )
    @action(detail=True, methods=["post"])
    def redeliver(self, request, pk=None):
        d = self.get_object()
        if not d.endpoint.active:
            return Response(
                {"detail": "the endpoint is disabled: enable it first (PATCH active=true)"},
                status=status.HTTP_409_CONFLICT,
            )
        if d.status == "pending":
            return Response(
                {"detail": "the delivery is being delivered"}, status=status.HTTP_409_CONFLICT
            )
        events.send(delivery.redeliver(d).pk)
        return Response(DeliveryDetailSerializer(d).data, status=status.HTTP_202_ACCEPTED)


def _site(request, raw, *, edit: bool = False) -> Site:
    try:
        site = access.sites_of(request.user).get(pk=int(raw))
    except (TypeError, ValueError, Site.DoesNotExist):
        raise ValidationError({"site": ["no such site"]}) from None
    if edit:
        require_engineer(request.user, site)
    return site


class ModelImportView(APIView):
    """POST multipart/form-data: site, file (a Brick model in Turtle, a Haystack 4 JSON or
    Zinc export), format (brick, haystack-json, haystack-zinc; else by the file's extension),
    and optionally kp, ti, td, action for the new loops. The answer lists the loops found
    (created or given their ids), each point's role, and what could not be placed, by id."""

    parser_classes = [parsers.MultiPartParser, parsers.FormParser]

    @extend_schema(
        request={"multipart/form-data": OpenApiTypes.OBJECT},
        responses={200: OpenApiTypes.OBJECT, 201: OpenApiTypes.OBJECT},
    )
    def post(self, request):
        site = _site(request, request.data.get("site"), edit=True)
        upload = request.FILES.get("file")
        if upload is None:
            raise ValidationError({"file": ["a Brick or Haystack model is required"]})
        data = upload.read(imports.MAX_BYTES + 1)
        if len(data) > imports.MAX_BYTES:
            raise ValidationError({"file": [f"is larger than {imports.MAX_BYTES} bytes"]})
        try:
            fmt = imports.format_of(upload.name or "", request.data.get("format", ""))
            text = data.decode("utf-8-sig")
            controller = {k: request.data.get(k) for k in imports.CONTROLLER_KEYS}
            report = imports.import_model(site, request.user, text, fmt, controller=controller)
        except UnicodeDecodeError:
            raise ValidationError({"file": ["is not UTF-8 text"]}) from None
        except LoopcheckError as exc:
            raise ValidationError({"file": [exc.message], "code": exc.code}) from None
        except RecordError as exc:
            raise ValidationError(exc.errors) from None
        created = any(lp["created"] for lp in report["loops"])
        return Response(report, status=status.HTTP_201_CREATED if created else status.HTTP_200_OK)


class ModelExportView(APIView):
    """GET .../export/brick/?site=ID or .../export/haystack/?site=ID: the site's loops with their points and latest
    results (status, eta, suggestion) as Brick Turtle (text/turtle) or a Haystack 4 JSON grid
    (application/json), every id as the import gave it."""

    @extend_schema(
        parameters=[OpenApiParameter("site", int, required=True)],
        responses={
            (200, "text/turtle"): OpenApiResponse(OpenApiTypes.STR),
            (200, "application/json"): OpenApiResponse(OpenApiTypes.OBJECT),
        },
    )
    def get(self, request, fmt: str):
        try:
            site = access.sites_of(request.user).get(pk=int(request.query_params.get("site")))
        except (TypeError, ValueError, Site.DoesNotExist):
            raise NotFound("no such site") from None
        _, content_type, ext = exports.FORMATS[fmt]
        response = HttpResponse(exports.export(site, fmt), content_type=content_type)
        response["Content-Disposition"] = f'inline; filename="loops-site-{site.pk}.{ext}"'
        return response
