from django.apps import AppConfig


class IntegrationConfig(AppConfig):
    name = "webapp.integration"
    label = "integration"
    verbose_name = "BMS integration"
    default_auto_field = "django.db.models.BigAutoField"
