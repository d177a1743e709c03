"""URL map: pages at /, site members at /sites/, the Django admin for staff at /admin/, the
REST API at /api/v1/ (deprecated aliases at /api/; ``api/versions.py``), its OpenAPI document
and offline docs."""

from django.contrib import admin
from django.contrib.auth import views as auth_views
from django.urls import include, path
from django.views.generic.base import RedirectView

from webapp.api.throttle import LoginView
from webapp.sites.passwords import ChangePassword

urlpatterns = [
    path("login/", LoginView.as_view(), name="login"),
    path("logout/", auth_views.LogoutView.as_view(), name="logout"),
    path("password/", ChangePassword.as_view(), name="password-change"),
    path("admin/", admin.site.urls),
    path("sites/", include("webapp.sites.urls")),
    path("favicon.ico", RedirectView.as_view(url="/static/webapp/favicon.svg", permanent=True)),
    path("", include("webapp.api.v1")),  # the API: /api/v1/ ...
    path("", include("webapp.api.unversioned")),  # ... and its deprecated aliases under /api/
    path("", include("webapp.measured.urls")),
    path("", include("webapp.loops.urls")),
    path("", include("webapp.assessments.urls")),
    path("", include("webapp.live.urls")),
    path("", include("webapp.protocols.urls")),
]
