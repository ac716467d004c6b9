"""pythonfmu slave sources: ``iwip_plant.IWIPPlant`` and ``adaptive_idapbc.AdaptiveIDAPBC``.

Each script is built into an FMU together with ``fmu_common.py`` and the ``plant_model``
and ``controller`` packages as project files (see :mod:`cosim.build`).
"""
