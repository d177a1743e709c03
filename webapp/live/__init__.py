"""Live sessions: assessments whose controller under test is external and answers every step
over the API (``assessment.loop.live`` is the engine side).

models (LiveSession, ScenarioPart) -> store (the Redis key space a worker and the web share)
-> flow (sessions and parts in the database) -> tasks (Celery) -> launch (the tasks of a run)
-> api, views (the controller's and the engineer's side). The app hooks into an assessment's
run through ``webapp.assessments.signals`` (``apps.LiveConfig.ready``); the assessments app
imports nothing of it. ``bacnet`` runs the sessions of a DDC controller over BACnet: the
same sessions, their tested run paced on the plant's BACnet device and mirrored into the store.
"""
