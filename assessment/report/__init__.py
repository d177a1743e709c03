"""What people read: the sentences of both reports, labels with units, the one column
spec of the scenario table, plotly figures and report.html; the acceptance protocol as HTML,
its still SVG figures and its PDF.
"""

__all__ = [
    "columns",
    "figure_html",
    "html",
    "labels",
    "narrative",
    "pdf",
    "plots",
    "protocol",
    "svg",
    "run_figures",
]
