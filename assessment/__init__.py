"""Loopcheck's assessment engine: the method, free of any web framework.

Design of experiments -> closed-loop co-simulation with an FMU and an optimal reference PID ->
KPIs, eta = KPI_opt / KPI_tested, worst cases and a verified suggestion.
"""

__version__ = "0.1.0"
