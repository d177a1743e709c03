from django.apps import AppConfig


class MeasuredConfig(AppConfig):
    name = "webapp.measured"
    label = "measured"
    verbose_name = "Measured data"

    def ready(self) -> None:
        # The workers' watchdog sweeps the calibrations' leases too.
        from webapp.assessments import watchdog
        from webapp.measured import leases

        if leases.sweep not in watchdog.ALSO:
            watchdog.ALSO.append(leases.sweep)
