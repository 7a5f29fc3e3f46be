"""docs/scenario-format.md, made from the code's own declarations so that it cannot drift:
the keys and types of :data:`scenario.SCHEMA`, their words (:data:`scenario.KEY_DOCS`,
``core.energy.ECCO_KEYS``), their defaults (:class:`scenario.Scenario`'s fields, the
implicit algorithm's arguments, ECCO_KEYS), the allowed names, the ``[ports]`` keys and
every controller's declared parameters (``robocosim.controllers``).

    python -m robocosim.orchestrator.system.scenario_format docs/scenario-format.md
"""

from __future__ import annotations

import inspect
import math
import sys
from pathlib import Path

from ..core import implicit
from ..core.energy import ECCO_KEYS
from . import scenario as sc

#: section.key -> the Scenario field holding its value, where the names differ
FIELDS = {"controller.name": "controller", "controller.period": "controller_period",
          "controller.parameters": "controller_parameters",
          "controller.replaces": "controller_replaces",
          "initial_state.from_controller": "initial_from_controller",
          "output.variables": "output_variables"}
#: section.key -> the names it takes
CHOICES = {"simulation.algorithm": sc.ALGORITHMS, "simulation.coupling": sc.COUPLINGS,
           "simulation.implicit_inner": implicit.INNER,
           "simulation.implicit_hold": implicit.HOLDS,
           "simulation.implicit_nonconvergence": implicit.NONCONVERGENCE,
           "simulation.implicit_first_guess": implicit.FIRST_GUESSES}
TOML_TYPES = {str: "string", int: "integer", float: "float", bool: "boolean", list: "array",
              dict: "table"}


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{}" if not value else "{ " + ", ".join(
            f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    return str(value)


def _type(types) -> str:
    types = types if isinstance(types, tuple) else (types,)
    if set(types) == {int, float}:
        return "number"
    return " or ".join(TOML_TYPES[t] for t in types)


def _default(key: str) -> str:
    section, _, name = key.rpartition(".")
    docs = sc.KEY_DOCS.get(key)
    if docs and docs[1]:
        return docs[1]
    if name in ECCO_KEYS:
        default = ECCO_KEYS[name][0]
        return "-" if default is None else f"`{_toml(default)}`"
    if name in implicit.KEYS:
        arg = implicit.KEYS[name][1]
        default = inspect.signature(implicit.ImplicitAlgorithm.__init__).parameters[arg].default
        return f"`{_toml(default)}`"
    if SCHEMA_TYPES(key) is dict and section == "":
        return "-"
    field = FIELDS.get(key, name)
    blank = sc.Scenario(path=None, system=Path("."))
    if not hasattr(blank, field):
        raise KeyError(f"{key}: no Scenario field {field!r}: add it to FIELDS or give its "
                       "default in KEY_DOCS")
    value = getattr(blank, field)
    return "-" if value is None else f"`{_toml(value)}`"


def SCHEMA_TYPES(key: str):
    section, _, name = key.rpartition(".")
    return sc.SCHEMA[section][name]


def _words(key: str) -> str:
    name = key.rpartition(".")[2]
    if key in sc.KEY_DOCS:
        words = sc.KEY_DOCS[key][0]
    elif name in ECCO_KEYS:
        words = ECCO_KEYS[name][3] + " (algorithm ecco)"
    else:
        raise KeyError(f"scenario key '{key}' has no words: add it to scenario.KEY_DOCS")
    if key in CHOICES:
        words += ": " + ", ".join(f"`{c}`" for c in CHOICES[key])
    if name.startswith("implicit_"):
        words += " (algorithm implicit only)"
    return words.replace("|", "\\|")


def _table(section: str) -> list[str]:
    rows = ["| key | type | default | what it sets |", "|---|---|---|---|"]
    for name, types in sc.SCHEMA[section].items():
        key = f"{section}.{name}" if section else name
        rows.append(f"| `{name}` | {_type(types)} | {_default(key)} | {_words(key)} |")
    return rows


def _controllers() -> list[str]:
    from robocosim.controllers import CONTROLLERS, parameter_spec

    lines = []
    for name, cls in CONTROLLERS.items():
        doc = (inspect.getdoc(cls) or "").split("\n\n")[0].replace("\n", " ")
        lines += ["", f"### `{name}`", "", doc, "",
                  "| parameter | type | default | what it sets |", "|---|---|---|---|"]
        for param, spec in parameter_spec(name).items():
            lines.append(f"| `{param}` | {spec.expected()} | `{_toml(spec.default)}` | "
                         f"{spec.doc.replace('|', chr(92) + '|')} |")
    return lines


def markdown() -> str:
    """The page, every key of SCHEMA in it (a key without words raises KeyError)."""
    lines = [
        "# The scenario format",
        "",
        "<!-- made by `bash dev/scenario-format` from orchestrator/system/scenario.py, "
        "core/energy.py, core/implicit.py and controllers/: edit those, not this page "
        "(tests/test_docs.py checks it) -->",
        "",
        "A scenario is a TOML file naming a system (SSP) and how to run it. Every key is "
        "checked: an unknown key or a wrong type is an error naming the file and line, "
        "with the closest key. Times and the step a scenario leaves out come from the "
        "SSD's `DefaultExperiment`.",
        "",
        "```toml",
        *sc.__doc__.split("```toml\n", 1)[1].split("```", 1)[0].rstrip().splitlines(),
        "```",
        "",
        "## Top level",
        "",
        *_table(""),
    ]
    for section in ("simulation", "controller", "initial_state", "output", "controller_fmu"):
        lines += ["", f"## `[{section}]`", "", *_table(section)]
    lines += ["", "## `[plant]`", "",
              "`quantity = [source, ...]`: where a controller's plant quantity (its `PLANT`; "
              "the paper's laws need `link_lengths`, two lengths [m]) comes from. A source is "
              "an FMU parameter `\"instance.variable\"` (its value as the run sets it, "
              "converted from its declared unit), a system parameter connector, or a number "
              "in the quantity's unit. Left out: the law's declared sources (`arm.l1`, "
              "`arm.l2`), else `[initial_state] link_lengths`; a source that is not there "
              "refuses the run by name. See [controllers](controllers.md)."]
    lines += ["", "## `[start_values]`", "",
              "`\"instance.variable\" = value` or `connector = value`: a number, boolean or "
              "string, typed against what it sets (a Boolean takes `true`/`false`, an "
              "Integer a whole number, a Real a finite number). Set after the SSD's "
              "parameter bindings. `--set NAME=VALUE` on the command line (and "
              "`set={...}` in Python) adds to them.",
              "", "## `[replace]`", "",
              "`instance = \"path/to/Other.fmu\"`: the FMU behind an SSD component, "
              "relative to the scenario file; see [vendor swaps](vendor-swaps.md).",
              "", "## `[ports]`", "",
              "`\"instance.connector\" = \"variable\"`, or a table with these keys:", "",
              "| key | type | what it states |", "|---|---|---|"]
    port_words = {"variable": "the new FMU's variable behind the connector (required)",
                  "unit": "the variable's unit, by name (not with factor/offset)",
                  "factor": "connector value = factor * variable + offset",
                  "offset": "added after the factor (default 0; factor then defaults to 1)"}
    for name, types in sc.PORT_KEYS.items():
        lines.append(f"| `{name}` | {_type(types)} | {port_words[name]} |")
    lines += ["", "## Controllers and their parameters", "",
              "`[controller] name` is one of these; `parameters` takes the parameters of "
              "that law (an unknown one, or a value of the wrong type, is refused by name).",
              *_controllers()]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    text = markdown()
    if len(sys.argv) > 1:
        Path(sys.argv[1]).write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
