"""IWIPPlant: Inertia wheel inverted pendulum, plant (FMI 3.0), generated; do not edit."""
from fmu_fmi3 import Fmi3Slave
from generated_slave import GeneratedPlantLogic
import generated_iwip_plant as GENERATED


class IWIPPlant(GeneratedPlantLogic, Fmi3Slave):
    """Inertia wheel inverted pendulum, plant."""

    GENERATED = GENERATED
