"""The pages of live sessions, under their assessment's URL."""

from django.urls import path

from webapp.live import views

urlpatterns = [
    path("assessments/<int:pk>/live/<int:index>/", views.live_session, name="live-session"),
    path(
        "assessments/<int:pk>/live/<int:index>.json",
        views.live_session_json,
        name="live-session-json",
    ),
    path(
        "assessments/<int:pk>/live/<int:index>/<str:action>/",
        views.live_session_action,
        name="live-session-action",
    ),
]
