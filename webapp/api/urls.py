"""The API's one URL map: every app's API URL module is included here, once, and served under
/api/v1/ and (deprecated) /api/ (``api/versions.py``). An app adds its module to ``urlpatterns``
below."""

from django.urls import include, path
from drf_spectacular.renderers import (
    OpenApiJsonRenderer,
    OpenApiJsonRenderer2,
    OpenApiYamlRenderer,
    OpenApiYamlRenderer2,
)
from drf_spectacular.views import SpectacularAPIView, SpectacularRedocView, SpectacularSwaggerView
from rest_framework.routers import DefaultRouter

from webapp.api import versions, views
from webapp.api.throttle import TokenView
from webapp.live import api as live

router = DefaultRouter()
router.register("sites", views.SiteViewSet, basename="site")
router.register("system-models", views.SystemModelViewSet, basename="system-model")
router.register("series", views.SeriesFileViewSet, basename="series")
router.register("assessments", views.AssessmentViewSet, basename="assessment")
router.register("live-sessions", live.LiveSessionViewSet, basename="live-session")


class SchemaView(SpectacularAPIView):
    """The OpenAPI schema, shown in a browser rather than downloaded: JSON (application/json)
    by default, YAML with ?format=yaml (application/yaml), both inline; the OpenAPI media types
    for clients that ask for them."""

    renderer_classes = [
        OpenApiJsonRenderer2,
        OpenApiYamlRenderer2,
        OpenApiYamlRenderer,
        OpenApiJsonRenderer,
    ]

    # Not overrides of get(): the parent's get carries the schema of this endpoint.
    def initial(self, request, *args, **kwargs):
        super().initial(request, *args, **kwargs)
        self.urlconf = versions.urlconf_of(request)  # this version's paths only

    def finalize_response(self, request, response, *args, **kwargs):
        response = super().finalize_response(request, response, *args, **kwargs)
        response["Content-Disposition"] = "inline"
        return response


app_name = "api"

# The docs pages fetch the document of their own version (a path relative to theirs).
urlpatterns = [
    path("token/", TokenView.as_view(), name="api-token"),
    path("schema/", SchemaView.as_view(), name="api-schema"),
    path("docs/", SpectacularSwaggerView.as_view(url="../schema/"), name="api-docs"),
    path("redoc/", SpectacularRedocView.as_view(url="../schema/"), name="api-redoc"),
    path("live/", include("webapp.live.api_urls")),
    path("", include("webapp.protocols.api_urls")),
    path("", include(router.urls)),
    path("", include("webapp.loops.api_urls")),
    path("", include("webapp.measured.api_urls")),
    path("", include("webapp.integration.api_urls")),
]
