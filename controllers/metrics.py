"""Figures of merit a law declares for its runs (``METRICS``), computed by the master from
the recorded signals (orchestrator/outputs/metrics.py) into metrics.json.

A :class:`Metric` makes one number a recorded row from named signals, ``norm``: scale times
the Euclidean norm of ``references - signals`` (an error), or ``largest``: scale times the
largest magnitude among ``signals``; ``keys`` says which statistics of that number over the
run go into metrics.json under which names: ``max``, ``min``, ``rms``, ``last``,
``rms_first_half``, ``rms_second_half`` (the run's halves in time), ``max_after_settling``
(from ``settling_s`` after the start). ``absent``: the keys written as null when the
recording lacks the signals (or has no row). A run without a Python controller is measured
with :data:`PAPER_METRICS`, where its recording has their signals.
"""

from __future__ import annotations

from dataclasses import dataclass

CURRENT_SETTLING_S = 0.05  # "after the first 50 ms" (issue 4)
STATISTICS = ("max", "min", "rms", "last", "rms_first_half", "rms_second_half",
              "max_after_settling")


@dataclass(frozen=True)
class Metric:
    kind: str  # "norm" or "largest"
    signals: tuple[str, ...]
    references: tuple[str, ...] = ()
    scale: float = 1.0
    keys: tuple[tuple[str, str], ...] = ()  # (statistic, metrics.json key), in order
    absent: tuple[str, ...] = ()
    settling_s: float = CURRENT_SETTLING_S

    def __post_init__(self):
        if self.kind not in ("norm", "largest"):
            raise ValueError(f"metric kind {self.kind!r}: norm or largest")
        if self.kind == "norm" and len(self.references) != len(self.signals):
            raise ValueError(f"metric {self.keys}: as many references as signals")
        bad = [s for s, _ in self.keys if s not in STATISTICS]
        if bad or not self.signals:
            raise ValueError(f"metric {self.keys}: statistics are {', '.join(STATISTICS)}")

    @property
    def names(self) -> set[str]:
        return {*self.signals, *self.references}


def error_norm(name: str, signals, references, unit: str, scale: float = 1.0,
               statistics=("max", "rms")) -> Metric:
    """|references - signals| times `scale`, as ``<statistic>_<name>_<unit>`` keys."""
    keys = tuple((s, f"{s}_{name}_{unit}") for s in statistics)
    return Metric("norm", tuple(signals), tuple(references), scale, keys,
                  tuple(k for _, k in keys))


def largest(name: str, signals, unit: str, scale: float = 1.0) -> Metric:
    """The largest |signal| over the run, as ``max_<name>_<unit>``."""
    key = f"max_{name}_{unit}"
    return Metric("largest", tuple(signals), (), scale, (("max", key),), (key,))


#: the paper's figures of merit (Section 5): the task error |X_d - X| [mm] against the
#: controller's x_d, y_d; the joint error |q_d - q| [mrad] against its q_hat_d (eq. 33);
#: the largest voltage and current; the current error |i - i_d| [A], also after 50 ms
PAPER_METRICS = (
    Metric("norm", ("x", "y"), ("x_d", "y_d"), 1e3,
           (("max", "max_task_error_mm"), ("min", "min_task_error_mm"),
            ("rms", "rms_task_error_mm"), ("last", "final_task_error_mm"),
            ("rms_first_half", "rms_task_error_first_half_mm"),
            ("rms_second_half", "rms_task_error_second_half_mm")),
           ("max_task_error_mm", "rms_task_error_mm", "final_task_error_mm")),
    Metric("norm", ("q1", "q2"), ("q1_d", "q2_d"), 1e3, (("max", "max_joint_error_mrad"),),
           ("max_joint_error_mrad",)),
    largest("voltage", ("u1", "u2"), "V"),
    largest("current", ("i1", "i2"), "A"),
    Metric("norm", ("i1", "i2"), ("i1_d", "i2_d"), 1.0,
           (("max", "max_current_error_A"),
            ("max_after_settling", "max_current_error_after_50ms_A")),
           ("max_current_error_A", "max_current_error_after_50ms_A")),
)
