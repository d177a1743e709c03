"""The protocols' API routes, relative to the API's root."""

from django.urls import path

from webapp.protocols import api

urlpatterns = [
    path("protocols/<int:pk>/", api.ProtocolDetail.as_view(), name="api-protocol"),
    path("protocols/<int:pk>/verify", api.ProtocolVerify.as_view(), name="api-protocol-verify"),
]
