"""The shape every controller has, as the master sees it.

A controller is a discrete-time block with sample period ``dt`` [s]. At each
sample it reads the named measurements ``inputs`` (system output connectors,
in that order), returns the commands ``outputs`` (system input connectors)
and the extra recorded ``signals`` (references, desired currents), and keeps
its own state between samples. The master holds its commands between samples
(zero-order hold).

Its parameters are declared in ``PARAMETERS`` (name -> controllers.params.Spec:
kind, default, bounds, choices); every value is checked against its
declaration when the controller is made.

What it needs to know of the plant before its first sample (the arm's true link
lengths, for the paper's laws) it declares in ``PLANT`` (name -> :class:`PlantNeed`);
the master resolves each from where the scenario's ``[plant]`` table says (an FMU
parameter, a system parameter connector or a number), else from the need's
declared default source, converted to the need's unit, or refuses the run naming
what is missing. A law that declares needs takes them as ``plant`` when made.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PlantNeed:
    """`size` numbers in `unit` that a law needs from the plant: `doc` says what they are;
    `default`, where they come from when the scenario's [plant] table does not say
    (FMU parameters ``instance.variable`` or system parameter connectors); `positive`:
    each must be > 0 (a length, a mass)."""

    doc: str
    size: int
    unit: str
    default: tuple[str, ...] = ()
    positive: bool = False


class DiscreteController:
    name = "controller"
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    signals: tuple[str, ...] = ()
    #: parameter name -> controllers.params.Spec
    PARAMETERS: dict = {}
    #: parameter name -> default, derived from PARAMETERS (for callers that read defaults)
    DEFAULTS: dict = {}
    #: what the law needs from the plant: name -> PlantNeed (see the module's docstring)
    PLANT: dict = {}
    #: its figures of merit (controllers.metrics.Metric), computed into metrics.json
    METRICS: tuple = ()
    #: connector -> the unit it reads or commands it in (robocosim's unit names: rad, A,
    #: V, ...); a system connector the SSD declares in another unit is refused (its
    #: values would pass unconverted). Empty: not checked
    UNITS: dict = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if "DEFAULTS" not in cls.__dict__:
            cls.DEFAULTS = {name: spec.default for name, spec in cls.PARAMETERS.items()}

    def __init__(self, dt: float, plant: dict | None = None):
        if not dt > 0.0:
            raise ValueError(f"controller period dt = {dt!r} s must be > 0")
        self.dt = float(dt)
        #: the PLANT quantities as the master resolved them (name -> tuple of floats)
        self.plant = dict(plant or {})

    def reset(self) -> None:
        """Forget the state of a previous run."""

    def step(self, t: float, y: tuple[float, ...]) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(commands, signals) at sample time t [s] from measurements y."""
        raise NotImplementedError

    def start_values(self) -> dict[str, float]:
        """The start values (system parameter connectors) with which the plant starts as
        this law wants it (``[initial_state] from_controller``); none by default."""
        return {}

    def check_plant(self, t0: float, starts: bool = True) -> None:
        """Refuse (ValueError, one line) a plant this law cannot control as it is set up:
        e.g. a path out of the arm's reach. `starts`: also the start values it asks for."""

    def describe(self) -> dict:
        """Parameters as written into a run's metadata."""
        return {"name": self.name, "dt": self.dt}
