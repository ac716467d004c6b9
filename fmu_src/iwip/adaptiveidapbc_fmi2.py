"""AdaptiveIDAPBC: Inertia wheel inverted pendulum, adaptive IDA-PBC (FMI 2.0), generated; do not edit."""
from fmu_fmi2 import Fmi2Slave
from generated_slave import GeneratedControllerLogic
import generated_iwip_controller as GENERATED


class AdaptiveIDAPBC(GeneratedControllerLogic, Fmi2Slave):
    """Inertia wheel inverted pendulum, adaptive IDA-PBC."""

    GENERATED = GENERATED
