"""The optimal reference PID of a scenario (paper eq. 4): the search and its simplex, the
step-test model and tuning rules, what the open-loop runs say about the plant, and the
cross-check of the references against each other.
"""

__all__ = [
    "crosscheck",
    "plant",
    "search",
    "simplex",
    "tuning",
]
