"""URL map: pages at /, the REST API at /api/, its OpenAPI document and offline docs."""

from django.contrib.auth import views as auth_views
from django.urls import include, path

from webapp.api.throttle import LoginView

urlpatterns = [
    path("login/", LoginView.as_view(), name="login"),
    path("logout/", auth_views.LogoutView.as_view(), name="logout"),
    path("api/", include("webapp.api.urls")),
    path("", include("webapp.assessments.urls")),
]
