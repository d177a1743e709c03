"""The deprecated aliases of version 1 under /api/ (``api/versions.py``: their headers)."""

from django.urls import include, path

urlpatterns = [path("api/", include("webapp.api.urls", namespace="unversioned"))]
