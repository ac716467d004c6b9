"""IWIPPlant: Inertia wheel inverted pendulum, plant (FMI 2.0), generated; do not edit."""
from fmu_fmi2 import Fmi2Slave
from generated_slave import GeneratedPlantLogic
import generated_iwip_plant as GENERATED


class IWIPPlant(GeneratedPlantLogic, Fmi2Slave):
    """Inertia wheel inverted pendulum, plant."""

    GENERATED = GENERATED
