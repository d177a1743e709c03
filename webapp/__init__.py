"""Loopcheck's web app: a thin Django and Celery layer over ``assessment.pipeline``."""

from webapp.celery import app as celery_app

__all__ = ["celery_app"]
