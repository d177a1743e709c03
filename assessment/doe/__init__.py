"""Design of experiments: samplers over the box of the varied signal parameters, and the
input functions that turn a scenario's parameters into time series.
"""

__all__ = [
    "samplers",
    "signals",
]
