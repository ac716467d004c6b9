"""Running a closed loop: ``runner`` (a scenario's runs through the master, CSVs, metrics,
figures), ``reference`` (monolithic scipy references of the same loop), ``external``
(libcosim, ecos and fmpy's container FMU as engines), ``plots`` (the scenario figure),
``figures`` (the child process that draws the figures while the CSVs are written)."""
