from django.apps import AppConfig


class MeasuredConfig(AppConfig):
    name = "webapp.measured"
    label = "measured"
    verbose_name = "Measured data"

    def ready(self) -> None:
        # Registers the calibration task in every process that loads the app: the Celery app
        # discovers the tasks of webapp.assessments only.
        from webapp.measured import tasks  # noqa: F401
