from django.apps import AppConfig


class LoopsConfig(AppConfig):
    # Its tasks (the periodic check) are found by the Celery app's autodiscovery in the workers
    # and in beat; the web process sends them by name and never imports them.
    name = "webapp.loops"
    label = "loops"
    verbose_name = "Loops"
