"""The SHACL shapes of the Loopcheck vocabulary (``loopcheck.shapes.ttl`` beside this module)
and the check of a Brick export against them with pyshacl (kept apart from ``brick``: pyshacl
takes a second to load, and the export itself does not need it)."""

from __future__ import annotations

from pathlib import Path

from pyshacl import validate as shacl
from rdflib import Graph

from assessment.semantic import brick

SHAPES = Path(__file__).with_name("loopcheck.shapes.ttl")


def validate(turtle: str) -> tuple[bool, str]:
    """pyshacl's verdict on an export against the Loopcheck shapes: (conforms, report text)."""
    shapes = Graph().parse(SHAPES, format="turtle")
    conforms, _, text = shacl(brick.parse(turtle), shacl_graph=shapes, inference="none")
    return bool(conforms), str(text)
