"""AdaptiveIDAPBC: Inertia wheel inverted pendulum, adaptive IDA-PBC (FMI 3.0), generated; do not edit."""
from fmu_fmi3 import Fmi3Slave
from generated_slave import GeneratedControllerLogic
import generated_iwip_controller as GENERATED


class AdaptiveIDAPBC(GeneratedControllerLogic, Fmi3Slave):
    """Inertia wheel inverted pendulum, adaptive IDA-PBC."""

    GENERATED = GENERATED
