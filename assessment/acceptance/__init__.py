"""Acceptance: the criteria a loop must meet (templates per bundled system type), the figures
of a run they judge, and the verdicts per criterion and scenario, for the tested controller,
the suggestion and a measured step test.
"""

__all__ = [
    "criteria",
    "measures",
    "templates",
    "verdicts",
]
