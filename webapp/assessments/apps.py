from django.apps import AppConfig
from django.db.models.signals import pre_delete


class AssessmentsConfig(AppConfig):
    name = "webapp.assessments"
    label = "assessments"
    verbose_name = "Assessments"

    def ready(self) -> None:
        # Imported here: models can be imported only once Django's app registry is populated.
        from webapp.assessments import liveflow
        from webapp.assessments.models import Assessment

        # A deleted assessment leaves no live-session keys or files behind.
        pre_delete.connect(liveflow.forget_store, sender=Assessment, dispatch_uid="live-store")
