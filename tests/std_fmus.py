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


def feedthrough(unit=None, variability=None, unit_out=None):
    """`unit`: of r_in and (unless `unit_out`) r_out; `variability` "discrete": r_out
    declared sampled."""
    v = [_var("r_in", 0, "input", "Real", 0.0, unit=unit),  # 1
         _var("r_out", 1, "output", "Real", initial="calculated", unit=unit_out or unit,
              variability=variability),  # 2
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


#: the same binaries under other model descriptions: name -> (model, description)
VARIANTS = {"FeedthroughVolt": ("Feedthrough", lambda: feedthrough(unit="V")),
            "FeedthroughSampled": ("Feedthrough", lambda: feedthrough(variability="discrete")),
            # a power bond for ecco: torque out of one, speed out of the other
            "TorqueOut": ("Feedthrough", lambda: feedthrough(unit="rad/s", unit_out="N.m")),
            "SpeedOut": ("Feedthrough", lambda: feedthrough(unit="N.m", unit_out="rad/s"))}


def build(out: Path) -> dict[str, Path]:
    """Every model compiled into `out`; raises CompileError (missing_compiler) without one."""
    from robocosim.fmus.cfmu import build_c_fmu

    built = {name: build_c_fmu(SOURCES / header, describe(), name, Path(out) / f"{name}.fmu",
                               skeleton=SOURCES / "std_fmu.c")
             for name, (header, describe) in MODELS.items()}
    for name, (model, describe) in VARIANTS.items():
        built[name] = build_c_fmu(SOURCES / MODELS[model][0], describe(), model,
                                  Path(out) / f"{name}.fmu", skeleton=SOURCES / "std_fmu.c")
    return built


def write_ssd(folder: Path, components: dict[str, Path], connections, *, stop=1.0, step=0.1,
              system_connectors=(), values=None, declare=False) -> Path:
    """A plain SSP 1.0 system in `folder`: `connections` as ("a.x", "b.u") or
    ("a.x", "b.u", factor, offset); `system_connectors` as (name, kind, type[, unit]);
    `values`: {"instance.variable": value} as a component parameter binding each;
    `declare`: the components' connected variables declared as connectors (libcosim
    wants them)."""
    import html

    values = values or {}
    folder.mkdir(parents=True, exist_ok=True)
    elements = []
    for name, fmu in components.items():
        bound = {k.split(".", 1)[1]: v for k, v in values.items() if k.split(".", 1)[0] == name}
        params = "".join(
            f'<ssv:Parameter name="{n}">'
            + (f'<ssv:Boolean value="{str(v).lower()}"/>' if isinstance(v, bool) else
               f'<ssv:Integer value="{v}"/>' if isinstance(v, int) else
               f'<ssv:Real value="{v!r}"/>') + "</ssv:Parameter>" for n, v in bound.items())
        binding = (f'<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
                   f'<ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>{params}'
                   f'</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
                   f'</ssd:ParameterBinding></ssd:ParameterBindings>') if bound else ""
        declared = ""
        if declare:  # each connected variable as a connector, typed as its FMU says
            from fmpy import read_model_description

            kinds = {v.name: v for v in read_model_description(
                str(folder / fmu)).modelVariables}
            used = [(c[0].split(".")[1], "output") for c in connections
                    if c[0].split(".")[0] == name] + [
                (c[1].split(".")[1], "input") for c in connections
                if c[1].split(".")[0] == name]
            declared = "<ssd:Connectors>" + "".join(
                f'<ssd:Connector name="{n}" kind="{k}"><ssc:{kinds[n].type}/></ssd:Connector>'
                for n, k in dict(used).items()) + "</ssd:Connectors>"
        elements.append(f'<ssd:Component name="{name}" source="{html.escape(str(fmu))}" '
                        f'type="application/x-fmu-sharedlibrary">{declared}{binding}'
                        "</ssd:Component>")

    def endpoint(side, text):
        inst, _, var = text.rpartition(".")
        return (f'{side}Element="{inst}" ' if inst else "") + f'{side}Connector="{var}"'

    links = []
    for c in connections:
        start, end = c[0], c[1]
        lt = (f'<ssc:LinearTransformation factor="{c[2]!r}" offset="{c[3]!r}"/>'
              if len(c) > 2 else "")
        links.append(f'<ssd:Connection {endpoint("start", start)} {endpoint("end", end)}>'
                     f'{lt}</ssd:Connection>' if lt else
                     f'<ssd:Connection {endpoint("start", start)} {endpoint("end", end)}/>')
    connectors = "".join(
        f'<ssd:Connector name="{c[0]}" kind="{c[1]}"><ssc:{c[2]}'
        + (f' unit="{c[3]}"' if len(c) > 3 and c[3] else "") + "/></ssd:Connector>"
        for c in system_connectors)
    units = sorted({c[3] for c in system_connectors if len(c) > 3 and c[3]})
    unit_defs = "".join(f'<ssc:Unit name="{u}"><ssc:BaseUnit/></ssc:Unit>' for u in units)
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssd:SystemStructureDescription version="1.0" name="std" '
        'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
        'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
        'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
        'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">'
        '<ssd:System name="std">'
        + (f"<ssd:Connectors>{connectors}</ssd:Connectors>" if connectors else "")
        + f'<ssd:Elements>{"".join(elements)}</ssd:Elements>'
        + (f'<ssd:Connections>{"".join(links)}</ssd:Connections>' if links else "")
        + "</ssd:System>"
        + (f"<ssd:Units>{unit_defs}</ssd:Units>" if unit_defs else "")
        + f'<ssd:DefaultExperiment startTime="0" stopTime="{stop!r}">'
        '<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
        '<osp:Algorithm>'
        f'<osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm>'
        "</ssc:Annotation></ssd:Annotations>"
        "</ssd:DefaultExperiment></ssd:SystemStructureDescription>\n")
    return ssd


STOPPER3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Stopper3" instantiationToken="{std-stopper3-1}"
  generationTool="robocosim tests/std_fmus.py" variableNamingConvention="flat">
  <CoSimulation modelIdentifier="Stopper3" canHandleVariableCommunicationStepSize="true"
    canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="y" valueReference="1" causality="output" variability="continuous"/>
    <Float64 name="stop_at" valueReference="2" causality="parameter" variability="fixed"
      start="0.95"/>
    <Boolean name="terminate" valueReference="3" causality="parameter" variability="fixed"
      start="true"/>
    <Int32 name="count" valueReference="4" causality="output" variability="discrete"
      initial="exact" start="0"/>
  </ModelVariables>
  <ModelStructure><Output valueReference="1"/><Output valueReference="4"/></ModelStructure>
</fmiModelDescription>
"""


def build_fmi3_stopper(out: Path) -> Path:
    """Stopper3.fmu: FMI 3.0's binaries folder is named by the platform tuple
    (x86_64-linux), not FMI 2.0's linux64, so it is zipped here."""
    import subprocess
    import tempfile
    import zipfile

    from fmpy import platform_tuple, sharedLibraryExtension
    from robocosim.fmus.cfmu import CompileError, c_compiler, first_error, fmi_headers

    cc, why = c_compiler()
    if cc is None:
        raise CompileError(why, missing_compiler=True)
    fmu = Path(out) / "Stopper3.fmu"
    with tempfile.TemporaryDirectory() as tmp:
        lib = Path(tmp) / f"Stopper3{sharedLibraryExtension}"
        done = subprocess.run([*cc, "-O2", "-shared", "-fPIC", "-std=c99", f"-I{fmi_headers()}",
                               str(SOURCES / "stopper3.c"), "-o", str(lib)],
                              capture_output=True, text=True)
        if done.returncode:
            raise CompileError(f"compiling stopper3.c failed: {first_error(done.stderr)}")
        with zipfile.ZipFile(fmu, "w") as z:
            z.writestr("modelDescription.xml", STOPPER3)
            z.write(lib, f"binaries/{platform_tuple}/{lib.name}")
    return fmu
