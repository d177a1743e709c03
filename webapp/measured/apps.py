from django.apps import AppConfig


class MeasuredConfig(AppConfig):
    name = "webapp.measured"
    label = "measured"
    verbose_name = "Measured data"
