"""The master algorithm: slaves, stepping algorithms, execution, observers, CLI.

One concept a module, as in libcosim: :mod:`slave` (one FMU instance),
:mod:`system` (which FMUs and how they connect, from SSP),
:mod:`scenario` (what to run), :mod:`algorithm` (how a step is ordered),
:mod:`execution` (the stepping loop), :mod:`observers` (recording, files,
progress), :mod:`metrics` and :mod:`plots` (what a run shows), :mod:`cli`.
"""
