"""Slave sources of the FMUs.

The models (``plant_slave.IWIPPlantLogic``, ``controller_slave.AdaptiveIDAPBCLogic``) and
what all slaves share (``fmu_common.SlaveLogic``) do not depend on the FMI version. Two
bindings put them on a slave class: ``fmu_fmi2.Fmi2Slave`` (pythonfmu, FMI 2.0) and
``fmu_fmi3.Fmi3Slave`` (pythonfmu3, FMI 3.0). The scripts ``iwip_plant.py``,
``adaptive_idapbc.py`` (FMI 2.0) and ``iwip_plant_fmi3.py``, ``adaptive_idapbc_fmi3.py``
(FMI 3.0) are a few lines each; :mod:`cosim.build` builds them into FMUs together with these
modules and the ``plant_model`` and ``controller`` packages.
"""
