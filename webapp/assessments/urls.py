from django.urls import path

from webapp.assessments import views

urlpatterns = [
    path("", views.dashboard, name="dashboard"),
    path("progress.json", views.progress, name="progress"),
    path("config-schema.json", views.config_schema, name="config-schema"),
    path("models/upload/", views.system_model_upload, name="system-model-upload"),
    path("models/<int:pk>/", views.system_model_detail, name="system-model"),
    path("series/upload/", views.series_upload, name="series-upload"),
    path("series/<int:pk>/", views.series_detail, name="series"),
    path("assessments/new/", views.assessment_new, name="assessment-new"),
    path("assessments/new/json/", views.assessment_json, name="assessment-new-json"),
    path("assessments/compare/", views.compare, name="compare"),
    path("assessments/<int:pk>/", views.assessment_detail, name="assessment"),
    path("assessments/<int:pk>/edit/", views.assessment_edit, name="assessment-edit"),
    path("assessments/<int:pk>/json/", views.assessment_json, name="assessment-json"),
    path("assessments/<int:pk>/report/", views.report, name="assessment-report"),
    path(
        "assessments/<int:pk>/report.html", views.report_download, name="assessment-report-download"
    ),
    path("assessments/<int:pk>/scenarios.csv", views.results_csv, name="assessment-csv"),
    path("assessments/<int:pk>/results.json", views.results_json, name="assessment-results-json"),
    path(
        "assessments/<int:pk>/scenarios/<int:index>/figure.json",
        views.scenario_figure,
        name="scenario-figure",
    ),
    path(
        "assessments/<int:pk>/scenarios/<int:index>/timeseries.csv",
        views.scenario_timeseries_csv,
        name="scenario-timeseries-csv",
    ),
    path(
        "assessments/<int:pk>/<str:action>/",
        views.assessment_action,
        name="assessment-action",
    ),
]
