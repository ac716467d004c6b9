"""AdaptiveIDAPBC as an FMI 3.0 co-simulation slave (pythonfmu3); the law is in controller_slave."""
from fmu_fmi3 import Fmi3Slave
from controller_slave import AdaptiveIDAPBCLogic


class AdaptiveIDAPBC(AdaptiveIDAPBCLogic, Fmi3Slave):
    """Adaptive IDA-PBC controller, FMI 3.0 co-simulation."""
