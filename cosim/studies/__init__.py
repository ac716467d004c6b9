"""Studies over many runs: ``claims`` (the language of the scenarios' ``[claim]`` rules),
``report`` (the reproduction report of the thesis' claims), ``certificate`` (certified gains
and regions of attraction), ``sweep`` (grids and Monte Carlo on dask), ``bench`` (cost per
step against the FMI floor), ``design_bench`` (cold and warm ``idapbc design``), ``inertia``
(the inertia-error analyses), ``integral`` (integral action on the passive output compared)."""
