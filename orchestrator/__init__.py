"""The master algorithm: slaves, stepping algorithms, execution, observers, CLI.

One concept a module, as in libcosim: :mod:`slave` (one FMU instance, FMI 2.0
or 3.0), :mod:`fmu_check` (refusing unusable FMUs), :mod:`system` (which FMUs
and how they connect, from SSP), :mod:`fitting` and :mod:`units` (a vendor's
FMU by configuration), :mod:`scenario` (what to run), :mod:`bus` (the values
the master moves), :mod:`algorithm` (how a step is ordered), :mod:`native`
(the same loop in C), :mod:`execution` (the stepping loop), :mod:`observers`
(recording, files, progress), :mod:`metrics`, :mod:`plots`, :mod:`summary`
(what a run shows), :mod:`reference` (the monolithic reference),
:mod:`reproduce` (Section 5), :mod:`sweep` (studies on Dask), :mod:`cli`.
"""
