"""Template filters: numbers and percentages for people."""

from django import template

from webapp.assessments.wording import num as _num
from webapp.assessments.wording import percent as _percent

register = template.Library()


@register.filter
def num(value, digits=3):
    """Three significant digits (or ``digits``); '—' for none."""
    return _num(value, int(digits))


@register.filter
def pct(fraction):
    """A fraction as a whole percentage."""
    return _percent(fraction)


@register.filter
def sortval(value):
    """A value for the table's data-sort attribute (empty for none)."""
    return (
        ""
        if value is None
        else repr(float(value))
        if isinstance(value, int | float)
        else str(value)
    )


@register.filter
def get(mapping, key):
    return (mapping or {}).get(key)


@register.filter
def status_order(status):
    """A scenario status's place in the table's sort order (ok, infeasible, failed, missing)."""
    from assessment.outcome import ORDER

    return ORDER.get(status, len(ORDER))
