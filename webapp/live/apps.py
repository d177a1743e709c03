from django.apps import AppConfig
from django.db.models.signals import pre_delete


class LiveConfig(AppConfig):
    name = "webapp.live"
    label = "live"
    verbose_name = "Live sessions"

    def ready(self) -> None:
        # Models and the modules that use them load once the app registry is ready.
        from webapp.assessments import signals, watchdog
        from webapp.assessments.models import Assessment
        from webapp.live import flow, launch, watch

        signals.run_planned.connect(launch.on_planned, sender=Assessment, dispatch_uid="live")
        signals.run_reset.connect(flow.on_reset, sender=Assessment, dispatch_uid="live")
        signals.run_cancelled.connect(flow.on_cancelled, sender=Assessment, dispatch_uid="live")
        # A deleted assessment leaves no live-session keys behind.
        pre_delete.connect(flow.forget_store, sender=Assessment, dispatch_uid="live-store")
        # The workers' watchdog finds sessions whose worker was lost.
        if watch.sweep not in watchdog.ALSO:
            watchdog.ALSO.append(watch.sweep)
        # The finish of a live run summarizes it: it holds the run's summary lease.
        if watch.FINISH not in watchdog.RENEWED:
            watchdog.RENEWED.append(watch.FINISH)
