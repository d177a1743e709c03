"""The URL map of API version 1: every module of ``api/urls.py`` under /api/v1/."""

from django.urls import include, path

urlpatterns = [path("api/v1/", include("webapp.api.urls", namespace="v1"))]
