"""Independent FMI 2.0 co-simulation FMUs for the standard-conformance tests.

C sources in tests/fmu_sources/std/ (written from the FMI 2.0 standard, no robocosim code),
compiled with fmus/cfmu.py as VendorMotor.fmu is; model descriptions below. Each has
Real, Integer and Boolean variables and a ModelStructure that says which outputs depend
on which inputs.
"""

from __future__ import annotations

from pathlib import Path

SOURCES = Path(__file__).resolve().parent / "fmu_sources" / "std"

_HEAD = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{name}" guid="{guid}"
  generationTool="robocosim tests/std_fmus.py" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canBeInstantiatedOnlyOncePerProcess="false"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
"""


def _var(name, vr, causality, kind, start=None, variability=None, initial=None, unit=None):
    variability = variability or ("fixed" if causality == "parameter" else
                                  "continuous" if kind == "Real" else "discrete")
    attrs = f' initial="{initial}"' if initial else ""
    start_attr = f' start="{start}"' if start is not None else ""
    unit_attr = f' unit="{unit}"' if unit else ""
    return (f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}" '
            f'variability="{variability}"{attrs}><{kind}{unit_attr}{start_attr}/>'
            "</ScalarVariable>\n")


def _description(name, guid, variables, outputs, initial_unknowns):
    """`outputs` / `initial_unknowns`: [(index, dependencies or None)], 1-based indices."""
    def unknowns(items):
        return "".join(f'<Unknown index="{i}"' + ("" if d is None else
                                                   f' dependencies="{" ".join(map(str, d))}"')
                       + "/>" for i, d in items)

    initial = (f"    <InitialUnknowns>{unknowns(initial_unknowns)}</InitialUnknowns>\n"
               if initial_unknowns else "")  # the schema wants at least one Unknown in it
    return (_HEAD.format(name=name, guid=guid) + "".join(variables) + "  </ModelVariables>\n"
            f"  <ModelStructure>\n    <Outputs>{unknowns(outputs)}</Outputs>\n{initial}"
            "  </ModelStructure>\n</fmiModelDescription>\n")


def feedthrough(unit=None):
    v = [_var("r_in", 0, "input", "Real", 0.0, unit=unit),  # 1
         _var("r_out", 1, "output", "Real", initial="calculated", unit=unit),  # 2
         _var("k", 2, "parameter", "Real", 1.0),  # 3
         _var("c", 3, "parameter", "Real", 0.0),  # 4
         _var("i_in", 0, "input", "Integer", 0),  # 5
         _var("i_out", 1, "output", "Integer", initial="calculated"),  # 6
         _var("di", 2, "parameter", "Integer", 0),  # 7
         _var("b_in", 0, "input", "Boolean", "false"),  # 8
         _var("b_out", 1, "output", "Boolean", initial="calculated"),  # 9
         _var("invert", 2, "parameter", "Boolean", "false")]  # 10
    deps = [(2, [1]), (6, [5]), (9, [8])]
    return _description("Feedthrough", "{std-feedthrough-1}", v, deps, deps)


def linear_state():
    v = [_var("u", 0, "input", "Real", 0.0),
         _var("x", 1, "output", "Real", 1.0, initial="exact"),
         _var("a", 2, "parameter", "Real", 2.0),
         _var("b", 3, "parameter", "Real", 1.0),
         _var("x0", 4, "parameter", "Real", 1.0)]
    return _description("LinearState", "{std-linear-state-1}", v, [(2, [])], [])


def stopper():
    v = [_var("y", 0, "output", "Real", initial="calculated"),
         _var("stop_at", 1, "parameter", "Real", 0.95),
         _var("count", 0, "output", "Integer", 0, initial="exact"),
         _var("terminate", 0, "parameter", "Boolean", "true")]
    return _description("Stopper", "{std-stopper-1}", v, [(1, []), (3, [])], [(1, [])])


MODELS = {"Feedthrough": ("feedthrough.h", feedthrough),
          "LinearState": ("linear_state.h", linear_state),
          "Stopper": ("stopper.h", stopper)}


def build(out: Path) -> dict[str, Path]:
    """Every model compiled into `out`; raises CompileError (missing_compiler) without one."""
    from robocosim.fmus.cfmu import build_c_fmu

    return {name: build_c_fmu(SOURCES / header, describe(), name, Path(out) / f"{name}.fmu",
                              skeleton=SOURCES / "std_fmu.c")
            for name, (header, describe) in MODELS.items()}
