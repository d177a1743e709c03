"""Measured data: trends of a BMS (units, clocks, locales), measured step tests and
their replay, loop health from normal operation, the calibration of a model to a trend with
its screening, fit, identifiability and report, and synthetic trends.
"""

__all__ = [
    "calibration",
    "calibration_config",
    "calibration_fit",
    "calibration_report",
    "health",
    "identifiability",
    "loop_synthetic",
    "replay",
    "screening",
    "steps",
    "synthetic",
    "time_axis",
    "trend_clock",
    "trend_numbers",
    "trend_reader",
    "trend_text",
    "trends",
    "units",
]
