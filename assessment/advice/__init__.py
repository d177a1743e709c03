"""Assessment and advice: KPIs of a run, eta and the worst cases, a scenario's outcome,
the robust suggestion with its search and checks, oscillation, margins, holdout (within the FMU's
horizon), falsification, the one rule of the recommendation, the summary's progress and the
scheduling hint.
"""

__all__ = [
    "analysis",
    "checks",
    "falsification",
    "holdout",
    "horizon",
    "kpi",
    "margin_checks",
    "margins",
    "oscillation",
    "outcome",
    "progress",
    "recommendation",
    "robust",
    "scheduling",
    "suggestion",
]
