"""The loops' pages; their API routes are in ``loops/api_urls.py``."""

from django.urls import path

from webapp.loops import views

urlpatterns = [
    path("loops/", views.league_page, name="loops"),
    path("loops/league.csv", views.league_csv, name="loops-csv"),
    path("loops/league.json", views.league_json, name="loops-json"),
    path("loops/report/", views.portfolio, name="loops-report"),
    path("loops/new/", views.loop_new, name="loop-new"),
    path("loops/import/", views.loop_import, name="loop-import"),
    path("loops/<int:pk>/", views.loop_detail, name="loop"),
    path("loops/<int:pk>/edit/", views.loop_edit, name="loop-edit"),
    path("loops/<int:pk>/trends/", views.loop_trend, name="loop-trend"),
    path("loops/<int:pk>/applied/", views.loop_applied, name="loop-applied"),
    path("loops/<int:pk>/assess/", views.loop_assess, name="loop-assess"),
    path("loops/<int:pk>/link/", views.loop_link, name="loop-link"),
    path("loops/<int:pk>/delete/", views.loop_delete, name="loop-delete"),
]
