"""The Django admin of system models and assessments, for staff (read mostly: results are
written by the workers)."""

from django.contrib import admin

from webapp.assessments.models import Assessment, SystemModel


@admin.register(SystemModel)
class SystemModelAdmin(admin.ModelAdmin):
    list_display = ["name", "site", "fmi_version", "size_bytes", "created_at"]
    list_filter = ["site"]
    search_fields = ["name", "model_name", "sha256"]
    readonly_fields = ["sha256", "size_bytes", "model_info", "warnings"]


@admin.register(Assessment)
class AssessmentAdmin(admin.ModelAdmin):
    list_display = ["name", "site", "status", "n_scenarios", "created_at"]
    list_filter = ["status", "site"]
    search_fields = ["name"]
    readonly_fields = ["resolved_config", "plan", "summary", "run_token", "error"]
