"""The config: the one JSON Schema (``schema/``) for the command line, the forms and the
API, read into typed, frozen objects, with the limits checked before and after parsing.
"""

__all__ = [
    "bacnet",
    "cost",
    "jsonguard",
    "loading",
    "magnitudes",
    "proposals",
    "requirements",
    "schema_rules",
]
