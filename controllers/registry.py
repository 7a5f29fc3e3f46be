"""Controllers by name, as scenario files name them, and their declared parameters.

A name is one of the built-in laws (``CONTROLLERS``, also registered as entry points of
the group ``robocosim.controllers`` in pyproject.toml), a name another installed package
registers in that group, or a class of the user's own: ``package.module:Class`` (importable
from sys.path) or ``path/to/file.py:Class`` (relative to the scenario file's folder). A
user's class is a :class:`~.base.DiscreteController` subclass (docs/controllers.md).
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import sys
from pathlib import Path

from .base import DiscreteController
from .laws import JointSpaceVoltageLaw, TaskSpaceVoltageLaw, TorqueLawOnMotors, TorqueTaskSpaceLaw
from .params import Spec, check_parameters
from .sampled import TaskSpaceSampledLaw

CONTROLLERS = {cls.name: cls for cls in (TorqueTaskSpaceLaw, TorqueLawOnMotors,
                                         JointSpaceVoltageLaw, TaskSpaceVoltageLaw,
                                         TaskSpaceSampledLaw)}
ENTRY_POINT_GROUP = "robocosim.controllers"


def source_files(name: str, base_dir: Path | None = None) -> list[Path]:
    """The source files of a controller named `module:Class` or `file.py:Class`: its file
    and the .py files beside it (which it may import); [] for a built-in or an entry
    point's (robocosim's own code, or an installed package's). A study's run key digests
    them, so an edited law is a new run."""
    import importlib.util

    if not isinstance(name, str) or ":" not in name or name in CONTROLLERS:
        return []
    target = name.rpartition(":")[0]
    if target.endswith(".py"):
        file = Path(target)
        if not file.is_absolute() and base_dir is not None:
            file = Path(base_dir) / file
    else:
        try:
            spec = importlib.util.find_spec(target)
        except (ImportError, ValueError):
            return []
        if spec is None or not spec.origin or not spec.origin.endswith(".py"):
            return []
        file = Path(spec.origin)
    if not file.is_file():
        return []
    return sorted({file, *file.parent.glob("*.py")})


def _from_file(file: Path, where: str):
    """The module of a controller's own .py file (loaded once a process, by its path and
    its content: an edited file is loaded again, never the old code)."""
    import hashlib

    if not file.is_file():
        raise ValueError(f"controller {where!r}: file {file} not found")
    content = hashlib.sha256(file.read_bytes()).hexdigest()[:16]
    key = f"_robocosim_user_controller_{abs(hash(str(file.resolve())))}_{content}"
    if key in sys.modules:
        return sys.modules[key]
    spec = importlib.util.spec_from_file_location(key, file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    folder = str(file.resolve().parent)  # its imports find the modules beside it, as a
    sys.path.insert(0, folder)           # script's do (while it loads)
    try:
        spec.loader.exec_module(module)
    except Exception as err:
        del sys.modules[key]
        raise ValueError(f"controller {where!r}: {file} fails to load: "
                         f"{type(err).__name__}: {err}") from None
    finally:
        sys.path.remove(folder)
    return module


def _user_class(name: str, base_dir: Path | None):
    """`module:Class` or `file.py:Class`, checked to be a DiscreteController."""
    target, _, attr = name.rpartition(":")
    if not target or not attr:
        raise ValueError(f"controller {name!r}: write module:Class or file.py:Class")
    if target.endswith(".py"):
        file = Path(target)
        if not file.is_absolute() and base_dir is not None:
            file = Path(base_dir) / file
        module = _from_file(file, name)
    else:
        try:
            module = importlib.import_module(target)
        except ImportError as err:
            raise ValueError(f"controller {name!r}: module {target!r} cannot be imported "
                             f"({err})") from None
    cls = getattr(module, attr, None)
    if cls is None:
        raise ValueError(f"controller {name!r}: {target} has no {attr!r}")
    if not (isinstance(cls, type) and issubclass(cls, DiscreteController)):
        raise ValueError(f"controller {name!r}: {attr} is not a subclass of "
                         "robocosim.controllers.DiscreteController")
    return cls


def _entry_point(name: str):
    """The class another installed package registers under `name`, or None. Read only for
    a name that is not built in: importlib.metadata costs a run tens of ms."""
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            cls = ep.load()
            if not (isinstance(cls, type) and issubclass(cls, DiscreteController)):
                raise ValueError(f"controller {name!r}: entry point {ep.value} is not a "
                                 "DiscreteController subclass")
            return cls
    return None


def controller_class(name: str, base_dir: Path | None = None):
    """The class of controller `name` (see the module docstring); ValueError naming the
    known ones otherwise."""
    if isinstance(name, str) and name in CONTROLLERS:
        return CONTROLLERS[name]
    if isinstance(name, str) and ":" in name:
        return _user_class(name, base_dir)
    cls = _entry_point(name) if isinstance(name, str) and name else None
    if cls is not None:
        return cls
    near = difflib.get_close_matches(str(name), list(CONTROLLERS), n=3, cutoff=0.5)
    raise ValueError(f"unknown controller {name!r}"
                     + (f" (close: {', '.join(near)})" if near else "")
                     + f"; known: {', '.join(CONTROLLERS)}, a name registered in the entry "
                     f"point group {ENTRY_POINT_GROUP}, or module:Class / file.py:Class")


def make_controller(name: str, dt: float, params: dict | None = None,
                    plant: dict | None = None, base_dir: Path | None = None):
    """The controller `name` with sample period dt [s] and its parameters, each checked
    against its declared type (ValueError naming the parameter, the value and what is
    expected); `plant`: its PLANT quantities, for a law that declares some."""
    cls = controller_class(name, base_dir)
    check_parameters(name, cls.PARAMETERS, params or {})  # also for a class that does not
    if cls.PLANT and plant is not None:
        return cls(dt, plant=plant, **(params or {}))
    return cls(dt, **(params or {}))


def parameter_spec(controller_name: str, base_dir: Path | None = None) -> dict[str, Spec]:
    """Name -> declared type (Spec: kind, default, doc, choices, minimum, strict,
    allow_inf; spec.expected() in words) of every parameter of `controller_name`."""
    return dict(controller_class(controller_name, base_dir).PARAMETERS)


def parse_parameter(controller_name: str, param: str, text: str,
                    base_dir: Path | None = None):
    """The value the command-line `text` means for `param` of `controller_name`, parsed
    against its declared type and checked: floats as Python reads them (inf only where
    allowed, never nan), integers in base 10, booleans only true/false/1/0 (any case),
    a choice exactly (bare or quoted), a pair as ``a,b`` or ``[a, b]``. ValueError naming
    the controller, the parameter, the text and what is expected otherwise."""
    specs = parameter_spec(controller_name, base_dir)
    if param not in specs:
        check_parameters(controller_name, specs, {param: None})  # raises, with close names
    try:
        return specs[param].parse(param, text)
    except ValueError as err:
        raise ValueError(f"controller '{controller_name}' parameter {err}") from None
