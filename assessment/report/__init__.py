"""What people read: the sentences of both reports, labels with units, the one column
spec of the scenario table, plotly figures and report.html.
"""

__all__ = [
    "columns",
    "figure_html",
    "html",
    "labels",
    "narrative",
    "plots",
    "run_figures",
]
