"""AdaptiveIDAPBC as an FMI 2.0 co-simulation slave (pythonfmu); the law is in controller_slave."""
from fmu_fmi2 import Fmi2Slave
from controller_slave import AdaptiveIDAPBCLogic


class AdaptiveIDAPBC(AdaptiveIDAPBCLogic, Fmi2Slave):
    """Adaptive IDA-PBC controller, FMI 2.0 co-simulation."""
