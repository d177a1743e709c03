"""The FMU layer, the only code that talks to fmpy: what a model description says, the
unpacked archive, one instance per process, one adapter per FMI version, model exchange, the
raw calls of the tight loops, the instance's log, the system (``fmu``) and its side of the
loop's port (``bound``).
"""

__all__ = [
    "archive",
    "bound",
    "bundled",
    "fmu",
    "fmu_description",
    "fmu_fmi",
    "fmu_fmi2",
    "fmu_fmi3",
    "fmu_instance",
    "fmu_log",
    "fmu_me",
    "rawcalls",
]
