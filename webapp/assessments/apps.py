from django.apps import AppConfig


class AssessmentsConfig(AppConfig):
    name = "webapp.assessments"
    label = "assessments"
    verbose_name = "Assessments"
