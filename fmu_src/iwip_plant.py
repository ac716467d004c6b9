"""IWIPPlant as an FMI 2.0 co-simulation slave (pythonfmu); the model is in plant_slave."""
from fmu_fmi2 import Fmi2Slave
from plant_slave import IWIPPlantLogic


class IWIPPlant(IWIPPlantLogic, Fmi2Slave):
    """Inertia wheel inverted pendulum, FMI 2.0 co-simulation."""
