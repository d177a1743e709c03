from django.apps import AppConfig


class AssessmentsConfig(AppConfig):
    name = "webapp.assessments"
    label = "assessments"
    verbose_name = "Assessments"

    def ready(self) -> None:
        # The watchdog connects its receivers (a worker's sweep thread starts when the worker
        # is ready; a summary's lease is held while it runs) once Django's apps are loaded:
        # its module imports the records. The Celery app itself imports no app.
        from webapp.assessments import watchdog  # noqa: F401
