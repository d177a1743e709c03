"""System models, assessments and their per-scenario results; the Celery workflow."""
