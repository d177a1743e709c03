"""The closed loop: a scenario made ready to simulate (its start state), the loop's one view of
the controlled system (``port``), the compiled master loop and its steady-state search, the controllers (built-in PID, controller FMU, an
external controller over HTTP and its reference client, a DDC controller over BACnet: the
plant's device and the paced loop) and the supervised sandbox.
"""

__all__ = [
    "bacnet_device",
    "bacnet_loop",
    "brent",
    "client",
    "controller_fmu",
    "controllers",
    "cosim",
    "live",
    "port",
    "prepared",
    "sandbox",
    "scenario",
]
