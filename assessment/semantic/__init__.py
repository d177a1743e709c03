"""A building's semantic model: the loops of its air handling units read from Brick (Turtle)
and Project Haystack (JSON, Zinc) with one table of point roles, and a site's loops with
their latest results written back in either.
"""

__all__ = ["brick", "haystack", "roles", "shapes"]
