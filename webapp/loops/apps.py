from django.apps import AppConfig


class LoopsConfig(AppConfig):
    name = "webapp.loops"
    label = "loops"
    verbose_name = "Loops"

    def ready(self) -> None:
        # Registers the periodic task in every process that loads the app: the Celery app
        # discovers the tasks of webapp.assessments only.
        from webapp.loops import tasks  # noqa: F401
