"""The live-controller endpoints under /api/live/ (the engineers' /api/live-sessions/ is in the
API's router, beside the other collections)."""

from django.urls import path

from webapp.live import api as live

urlpatterns = [
    path("<int:sid>/", live.LiveStatusView.as_view(), name="live-status"),
    path("<int:sid>/observation/", live.LiveObservationView.as_view(), name="live-observation"),
    path("<int:sid>/step/", live.LiveStepView.as_view(), name="live-step"),
    path("<int:sid>/trajectory/", live.LiveTrajectoryView.as_view(), name="live-trajectory"),
    path("<int:sid>/stop/", live.LiveStopView.as_view(), name="live-stop"),
]
