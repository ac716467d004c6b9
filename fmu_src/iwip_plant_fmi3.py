"""IWIPPlant as an FMI 3.0 co-simulation slave (pythonfmu3); the model is in plant_slave."""
from fmu_fmi3 import Fmi3Slave
from plant_slave import IWIPPlantLogic


class IWIPPlant(IWIPPlantLogic, Fmi3Slave):
    """Inertia wheel inverted pendulum, FMI 3.0 co-simulation."""
