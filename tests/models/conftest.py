"""Shared helpers of the model-library tests: the built FMUs and a thin fmpy slave wrapper."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

import models
from models.builder import FMI_VERSIONS
from models.spec import model_names

MODELS = model_names()


@pytest.fixture(scope="session")
def fmus() -> dict[tuple[str, str], Path]:
    """(model, FMI version) -> FMU path; built on first use (once for the whole session)."""
    return {(n, v): models.fmu_path(n, fmi_version=v) for n in MODELS for v in FMI_VERSIONS}


class Slave:
    """One co-simulation instance of an FMU through fmpy (FMI 2.0 or 3.0), by variable name."""

    def __init__(self, path: Path):
        md = read_model_description(str(path))
        self.fmi3 = md.fmiVersion.startswith("3")
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.description = md
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.unzipped = extract(str(path))
        self.fmu = cls(
            guid=md.instantiationToken if self.fmi3 else md.guid,
            unzipDirectory=self.unzipped,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="test",
        )
        self.fmu.instantiate()
        self.time = 0.0
        self.initialized = False

    def set(self, **values: float) -> None:
        refs = [self.vr[k] for k in values]
        (self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal)(refs, list(values.values()))

    def get(self, *names: str) -> list[float]:
        refs = [self.vr[n] for n in names]
        return list((self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal)(refs))

    def init(self, parameters: dict | None = None, inputs: dict | None = None) -> None:
        """Reset if used before, set parameters, initialize at t = 0 with the inputs."""
        if self.initialized:
            self.fmu.reset()
        self.set(**(parameters or {}))
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.set(**(inputs or {}))
        self.fmu.exitInitializationMode()
        self.time = 0.0
        self.initialized = True

    def step(self, h: float, n: int = 1) -> None:
        for _ in range(n):
            self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
            self.time += h

    def free(self) -> None:
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 - an instance that failed cannot terminate
            pass
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipped, ignore_errors=True)
