"""The measured data's pages; their API routes are in ``measured/api_urls.py``."""

from django.urls import path

from webapp.measured import views

urlpatterns = [
    path("measured/", views.index, name="measured"),
    path("measured/trends/upload/", views.trend_upload, name="measured-trend-upload"),
    path("measured/trends/<int:pk>/", views.trend_detail, name="measured-trend"),
    path("measured/trends/<int:pk>/mapping/", views.trend_mapping, name="measured-trend-mapping"),
    path("measured/trends/<int:pk>/options/", views.trend_options, name="measured-trend-options"),
    path("measured/trends/<int:pk>/steps/", views.trend_steps, name="measured-trend-steps"),
    path(
        "measured/trends/<int:pk>/steps/replay/",
        views.trend_replay,
        name="measured-trend-replay",
    ),
    path(
        "measured/trends/<int:pk>/calibrate/",
        views.calibration_new,
        name="measured-calibration-new",
    ),
    path("measured/calibrations/<int:pk>/", views.calibration_detail, name="measured-calibration"),
    path(
        "measured/calibrations/<int:pk>/progress.json",
        views.calibration_progress,
        name="measured-calibration-progress",
    ),
    path(
        "measured/calibrations/<int:pk>/cancel/",
        views.calibration_cancel,
        name="measured-calibration-cancel",
    ),
    path(
        "measured/calibrations/<int:pk>/version/",
        views.calibration_version,
        name="measured-calibration-version",
    ),
]
