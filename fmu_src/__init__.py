"""Slave sources of the FMUs.

``contract`` is the FMUs' contract: every variable of the plant and controller FMUs, the
runs, the regressor codes, the limits and the refusal messages, which the slaves, the
designer and the native FMUs read.

``generated_slave`` serves the plant and controller generated from a system description
(``controller.runtime``), with ``adaptive_law.GeneratedAdaptive`` as the adaptive law; the
IWIP's generated modules and FMU scripts are in ``fmu_src/generated/iwip/``. What all slaves
share (``fmu_common.SlaveLogic``, with ``fmu_units``, ``fmu_guards``, ``fmu_starts`` and
``fmu_exit``) does not depend on the FMI version. Two bindings put them on a slave class:
``fmu_fmi2.Fmi2Slave`` (pythonfmu, FMI 2.0) and ``fmu_fmi3.Fmi3Slave`` (pythonfmu3, FMI 3.0).
Each FMU script is a few lines; :mod:`cosim.build` builds it into an FMU together with the
modules it needs. Standard library only.
"""
