"""The integration's API routes (webhooks, their deliveries, the semantic import and export),
included by the API's URL map (``api/urls.py``)."""

from django.urls import path, re_path
from rest_framework.routers import SimpleRouter

from webapp.integration import api

router = SimpleRouter()
router.register("webhooks", api.WebhookEndpointViewSet, basename="webhook")
router.register("webhook-deliveries", api.DeliveryViewSet, basename="webhook-delivery")

urlpatterns = [
    path("semantic/import/", api.ModelImportView.as_view(), name="semantic-import"),
    re_path(
        r"^semantic/export/(?P<fmt>brick|haystack)/$",
        api.ModelExportView.as_view(),
        name="semantic-export",
    ),
    *router.urls,
]
