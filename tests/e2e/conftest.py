"""Settings, databases and people for the web tests (see tests/webapp/harness.py)."""

from tests.webapp.harness import (  # noqa: F401 - fixtures are found by name
    _media,
    django_db_modify_db_settings,
    people,
    people_tx,
)
