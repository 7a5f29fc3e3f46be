"""Connected inputs made consistent in Initialization Mode (FMI 2.0 section 3.2.3, 4.2.4).

Between ``fmi2EnterInitializationMode`` and ``fmi2ExitInitializationMode``, after the start
values and parameter bindings, every input a connection feeds is set from its source
(through the connection's factor and offset: its LinearTransformation and unit conversion),
so that the t0 row and the first step see the values the connections say, not the inputs'
start values. The order comes from the model descriptions' ``ModelStructure``: an output
depends on the inputs its ``InitialUnknowns`` and ``Outputs`` entries list (no
``dependencies`` attribute: on every input, as FMI 2.0 says); an input is set after every
input its source output depends on. Inputs that depend on each other through direct
feedthrough (an algebraic loop) are iterated, Gauss-Seidel, until no value changes by more
than ``TOLERANCE`` x (1 + |value|), at most ``MAX_ITERATIONS`` times; a loop that does not
settle is refused, naming its inputs.
"""

from __future__ import annotations

import math

from ..common.errors import SimulationError

TOLERANCE = 1e-12  # relative change of every input of a loop between two sweeps
MAX_ITERATIONS = 100


class InitialLoopError(SimulationError):
    """An algebraic loop of direct feedthrough that does not settle at t0."""


def output_dependencies(md) -> dict[str, set[str] | None]:
    """output name -> the input names it depends on (None: every input), from both the
    ``Outputs`` and the ``InitialUnknowns`` of the model description's ModelStructure."""
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    deps: dict[str, set[str] | None] = {}
    for unknown in list(getattr(md, "outputs", []) or []) + list(
            getattr(md, "initialUnknowns", []) or []):
        name = unknown.variable.name
        if unknown.dependencies is None:
            deps[name] = None
        elif name not in deps or deps[name] is not None:
            listed = {v.name for v in unknown.dependencies if v.name in inputs}
            deps[name] = (deps.get(name) or set()) | listed
    return deps


def _links(bus):
    """[(dst port, input index, src port, output index, factor, offset)] of every
    connection between two components."""
    by_buffer = {id(p.out_buf): p for p in bus.ports.values()}
    return [(p, di, by_buffer[id(src)], si, f, o)
            for p in bus.ports.values()
            for _dst, di, src, si, f, o in bus.transfers[p.name]]


def _components(nodes, edges):
    """Tarjan's strongly connected components of `nodes` (edges: node -> its
    prerequisites), prerequisites first."""
    index, low, on_stack, stack, out = {}, {}, set(), [], []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            out.append(group)

    for v in nodes:
        if v not in index:
            visit(v)
    return out


def initialization_plan(bus):
    """The connected inputs in the order to set them: [(links, loop)], each entry one
    input (loop False) or a set of inputs that depend on each other (loop True)."""
    links = _links(bus)
    deps = {name: output_dependencies(p.slave.model_description)
            for name, p in bus.ports.items()}
    # an input of a port, as an index into links; the prerequisites of link j are the
    # links into the source port whose input the source output depends on
    into = {}
    for j, (p, _di, *_rest) in enumerate(links):
        into.setdefault(p.name, []).append(j)
    edges = {}
    for j, (_p, _di, src, si, _f, _o) in enumerate(links):
        depends = deps[src.name].get(src.out_names[si], None)
        edges[j] = [m for m in into.get(src.name, [])
                    if depends is None or links[m][0].in_names[links[m][1]] in depends]
    plan = []
    for group in _components(range(len(links)), edges):
        loop = len(group) > 1 or group[0] in edges[group[0]]
        plan.append(([links[j] for j in sorted(group)], loop))
    return plan


def _set_one(link, t0):
    from .algorithm import read_outputs

    dst, di, src, si, f, o = link
    read_outputs(src, t0)  # its inputs set so far taken into account (FMI 2.0 4.2.4)
    value = src.out_buf[si] * f + o
    dst.in_buf[di] = value
    status = dst.set(dst.component, dst.in_vrs, dst.n_in, dst.in_buf)
    if status > 1:
        dst.slave._check("setting its inputs in initialization mode", status)
    return value


def make_inputs_consistent(bus, t0: float) -> dict:
    """Set every connected input from its source, in Initialization Mode (module
    docstring); each port's input array must hold the FMU's current inputs
    (Port.load_inputs) first. Returns what it did: the loops and their iterations, and
    each input it changed, [start value, consistent value]."""
    loops = []
    start = {(p.name, n): p.in_buf[i] for p in bus.ports.values()
             for i, n in enumerate(p.in_names)}
    for links, loop in initialization_plan(bus):
        if not loop:
            _set_one(links[0], t0)
            continue
        names = [f"{p.name}.{p.in_names[di]}" for p, di, *_ in links]
        previous = [p.in_buf[di] for p, di, *_ in links]
        for iteration in range(1, MAX_ITERATIONS + 1):
            values = [_set_one(link, t0) for link in links]
            worst = max(abs(v - w) / (1.0 + abs(w)) for v, w in zip(values, previous))
            if not all(map(math.isfinite, values)):
                worst = math.inf
                break
            if worst <= TOLERANCE:
                loops.append({"inputs": names, "iterations": iteration})
                break
            previous = values
        else:
            iteration = MAX_ITERATIONS
        if worst > TOLERANCE:
            raise InitialLoopError(
                f"initialization: the algebraic loop of direct feedthrough through "
                f"{', '.join(names)} does not settle: after {iteration} iteration(s) an "
                f"input still changes by {worst:.3g} (relative; tolerance {TOLERANCE:g}, at "
                f"most {MAX_ITERATIONS} iterations); break the loop (a component without "
                "direct feedthrough in it) or change its gains")
    # the inputs whose start value the connections changed: what the t0 row would have
    # shown without this (run.json records it)
    changed = {f"{p.name}.{n}": [start[(p.name, n)], p.in_buf[i]] for p in bus.ports.values()
               for i, n in enumerate(p.in_names) if p.in_buf[i] != start[(p.name, n)]}
    return {"loops": loops, "inputs_changed": changed,
            "tolerance": TOLERANCE, "max_iterations": MAX_ITERATIONS}
