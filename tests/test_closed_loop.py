"""The whole closed loop as three FMUs (Controller.fmu + Motor.fmu + TwoLinkArm.fmu).

The SSD scenarios/systems/closed_loop runs in robocosim three ways and in libcosim and
ecos unchanged:
- controller first, then the plant together (order = ["controller", ["motor", "arm"]]):
  the plant's trajectory is the Python-controller run of sim2_task_space to the last
  bit, the controller FMU's outputs that run's commands one row later (they are what
  it computed at the sample before);
- the Python controller in the FMU's place ([controller] replaces): sim2_task_space
  itself, every column to the last bit;
- plain Jacobi (as libcosim and ecos step it): the command of t_k reaches the motor on
  the step from t_k+1, checked against the motor's exact solution (models.motor) and
  against the Python law fed with the recorded measurements. libcosim and ecos give
  this trajectory to the last bit when robocosim steps on their clocks (libcosim:
  integer nanoseconds; ecos: t += h), and within 1e-9 (positions) and 1e-7 (currents,
  commands) relative on robocosim's own t0 + k h: the FMUs read t and h (the arm's
  disturbance Td(t), the motor's exact step), and the delayed loop's current
  oscillation amplifies their last-bit differences.
"""

import math

import numpy as np
import pytest
from conftest import SCENARIOS, import_optional
from robocosim.controllers import make_controller
from robocosim.models.motor import MotorParameters, current_after_held_step
from robocosim.orchestrator.cli.main import main
from robocosim.orchestrator.run.execution import run_scenario
from robocosim.orchestrator.system.scenario import load_scenario
from robocosim.orchestrator.system.ssd import read_system
from test_cross_tool import ECOS_NEEDS, _ecos_simulation

SYSTEM = SCENARIOS / "systems" / "closed_loop"
H, N = 1e-4, 1000  # 0.1 s: through the delayed loop's first current oscillation
PLANT = ("q1", "q2", "qd1", "qd2", "x", "y", "vx", "vy", "i1", "i2")
CONTROLLER = ("u1", "u2", "x_d", "y_d", "q1_d", "q2_d", "i1_d", "i2_d")
#: what the peers are compared on: (instance, variable) as they name it
PEER_SIGNALS = {"x": ("arm", "x"), "y": ("arm", "y"), "q1": ("arm", "q1"),
                "q2": ("arm", "q2"), "i1": ("motor", "i1"), "i2": ("motor", "i2"),
                "u1": ("controller", "u1"), "u2": ("controller", "u2")}


def _run(name, steps=N, **changes):
    sc = load_scenario(SCENARIOS / name)
    sc.stop_time = steps * H
    for key, value in changes.items():
        setattr(sc, key, value)
    result = run_scenario(sc)
    assert result.completed, result.stop_reason
    return result.results


@pytest.fixture(scope="module")
def python_run(fmus):
    return _run("sim2_task_space.toml")


@pytest.fixture(scope="module")
def jacobi_run(fmus):
    return _run("sim2_closed_loop.toml")


def test_the_ssd_starts_the_arm_where_the_python_controller_does(fmus):
    """The arm's parameter bindings are the task_space law's initial state to the bit."""
    bound = {p.target: p.value for p in read_system(SYSTEM).parameter_values}
    law = make_controller("task_space", H, {})
    (q1, q2), (qd1, qd2) = law.initial_state((0.75, 0.75))
    assert bound == {"arm.q1_start": q1, "arm.q2_start": q2, "arm.qd1_start": qd1,
                     "arm.qd2_start": qd2}


def test_controller_first_is_the_python_controller_run_to_the_last_bit(fmus, python_run):
    fmu = _run("sim2_closed_loop_controller_first.toml")
    assert len(fmu) == len(python_run) == N + 1
    for name in PLANT:
        assert np.array_equal(fmu[name], python_run[name]), name
    for name in CONTROLLER:  # row k + 1 holds what the FMU computed at its sample t_k
        assert np.array_equal(fmu[name][1:], python_run[name][:-1]), name
    assert np.ptp(fmu["x"]) > 0.005 and np.max(np.abs(fmu["u1"])) > 10  # the loop ran


def test_the_python_controller_in_the_fmus_place_is_sim2_task_space(fmus, python_run):
    r = _run("sim2_closed_loop_python.toml")
    assert r.dtype.names == python_run.dtype.names
    for name in r.dtype.names:
        assert np.array_equal(r[name], python_run[name]), name


def test_plain_jacobi_gives_the_motor_the_command_one_step_late(fmus, jacobi_run):
    r = jacobi_run
    # the FMU's outputs after step k are the law at t_k on the measurements at t_k
    law = make_controller("task_space", H, {"beta": 100.0, "lambda": 4.0, "gamma": 6.0})
    for k in range(200):
        u, sig = law.step(k * H, tuple(float(r[n][k]) for n in law.inputs))
        assert (r["u1"][k + 1], r["u2"][k + 1]) == u, k
        assert tuple(r[n][k + 1] for n in law.signals) == sig, k
    # ... and the motor steps from t_k with the output it had before: sampled at t_k-1
    # (0 V before the first sample); eq. (1) solved exactly over the held step
    m = MotorParameters()
    for k in range(200):
        for j in (0, 1):
            u = r[f"u{j + 1}"][k]
            i = current_after_held_step(r[f"i{j + 1}"][k], u, r[f"qd{j + 1}"][k], H,
                                        m.L[j], m.R[j], m.Kb[j])
            assert i == r[f"i{j + 1}"][k + 1], (k, j)
    assert r["u1"][0] == r["u2"][0] == 0.0


def test_plain_jacobi_delay_disturbs_the_current_loop_not_the_path(fmus, python_run,
                                                                   jacobi_run):
    """At 0.1 ms the paper's loop is near its stable step; one step of delay makes the
    current loop ring (the voltage jumps), while the task error barely moves."""
    def task_error_mm(r):
        t = r["time"]
        xd, yd = 0.8 + 0.2 * np.cos(math.pi * t), 1.0 + 0.2 * np.sin(math.pi * t)
        return 1e3 * np.hypot(xd - r["x"], yd - r["y"])

    late = np.asarray(jacobi_run["time"]) >= 0.05
    delayed = np.max(np.abs(jacobi_run["i1"] - jacobi_run["i1_d"])[late])
    prompt = np.max(np.abs(python_run["i1"][1:] - python_run["i1_d"][:-1])[late[1:]])
    assert delayed > 5 * prompt
    assert np.max(np.abs(jacobi_run["u1"])) > 1.2 * np.max(np.abs(python_run["u1"]))
    assert abs(np.max(task_error_mm(jacobi_run)) - np.max(task_error_mm(python_run))) < 0.5


def _peer_tolerance(name):
    # the peers pass their own times and steps (libcosim: k * 100000 ns / 1e9 and
    # t_k+1 - t_k in double; ecos: t += h), which the arm's disturbance Td(t) and the
    # motor's exact step read; the last-bit differences grow in the delayed loop's
    # current oscillation, through eq. (16)'s di_d/dt (divided by the period)
    return 1e-9 if name[0] in "xyq" else 1e-7


def _compare_with_peer(ours, theirs):
    for j, name in enumerate(PEER_SIGNALS):
        a, b = ours[name][1:], theirs[:, j]
        scale = max(1.0, float(np.max(np.abs(a))))
        assert np.max(np.abs(a - b)) <= _peer_tolerance(name) * scale, name
    assert np.ptp(ours["x"]) > 0.005


def libcosim_closed_loop(steps: int, step_size: float = H):
    """The closed-loop SSD in libcosim as it is: rows of PEER_SIGNALS at t_1 ... t_steps."""
    libcosim = import_optional("libcosimpy.CosimExecution")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = libcosim.CosimExecution.from_ssp_file(str(SYSTEM),
                                               step_size=int(round(step_size * 1e9)))
    index = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {name: {v.name.decode(): v.reference for v in ex.slave_variables(i)}
            for name, i in index.items()}
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    rows = []
    for _ in range(steps):
        ex.step(1)
        rows.append([obs.last_real_values(index[i], [refs[i][v]])[0]
                     for i, v in PEER_SIGNALS.values()])
    ex.stop()
    return np.array(rows)


def ecos_closed_loop(steps: int, step_size: float = H):
    """The closed-loop SSD in ecos: its parameter sets apply only when named at init."""
    EcosSimulation = _ecos_simulation()
    with EcosSimulation(step_size=step_size, ssp_path=str(SYSTEM)) as sim:
        sim.init(parameter_set="start_on_path")
        rows = []
        for _ in range(steps):
            sim.step(1)
            rows.append([sim.get_real(f"{i}::{v}") for i, v in PEER_SIGNALS.values()])
        sim.terminate()
    return np.array(rows)


def libcosim_clock(k: int, h: float) -> tuple[float, float]:
    """libcosim's time arithmetic: integer nanoseconds, t_k = k * h_ns / 1e9, and the step
    it passes is t_k+1 - t_k in double (cosim::to_double_duration)."""
    ns = round(h * 1e9)
    t, t_next = (k * ns) / 1e9, ((k + 1) * ns) / 1e9
    return t, t_next - t


def ecos_clock():
    """ecos's: t_k+1 = t_k + h accumulated in double, h passed as it is."""
    now = [0.0]

    def clock(k: int, h: float) -> tuple[float, float]:
        t = now[0]
        now[0] = t + h
        return t, h
    return clock


def run_on_clock(scenario: str, steps: int, clock):
    """robocosim's own Jacobi run of `scenario` with each step's (t, h) from `clock(k, h)`
    instead of t0 + k h (Python stepper: the algorithm object is called every step)."""
    from robocosim.orchestrator.core.observers import TimeSeriesRecorder
    from robocosim.orchestrator.run.execution import Execution

    class OnClock(Execution):
        def _instantiate(self):
            super()._instantiate()
            step, t0 = self.algorithm.step, self.scenario.start_time

            def step_on_clock(t, h):
                step(*clock(round((t - t0) / h), h))
            self.algorithm.step = step_on_clock

    sc = load_scenario(SCENARIOS / scenario)
    sc.stop_time = steps * H
    recorder = TimeSeriesRecorder()
    result = OnClock(sc, [recorder], False, "python").run()
    assert result.completed, result.stop_reason
    return recorder.results()


def _same_as_peer(ours, theirs):
    for j, name in enumerate(PEER_SIGNALS):
        assert np.array_equal(ours[name][1:], theirs[:, j]), name


def test_libcosim_runs_the_closed_loop_ssd_as_robocosims_plain_jacobi(fmus, jacobi_run):
    theirs = libcosim_closed_loop(N)
    _same_as_peer(run_on_clock("sim2_closed_loop.toml", N, libcosim_clock), theirs)
    _compare_with_peer(jacobi_run, theirs)  # on robocosim's own clock t0 + k h


def test_ecos_runs_the_closed_loop_ssd_as_robocosims_plain_jacobi(fmus, jacobi_run):
    assert ECOS_NEEDS  # the skip says what ecos lacks here
    theirs = ecos_closed_loop(N)
    _same_as_peer(run_on_clock("sim2_closed_loop.toml", N, ecos_clock()), theirs)
    _compare_with_peer(jacobi_run, theirs)


def test_the_controller_fmu_passes_fmpy_validation_and_robocosim_validate(fmus, capsys):
    from fmpy.validation import validate_fmu

    fmu = fmus["Controller"]
    assert validate_fmu(str(fmu)) == []
    assert main(["validate", str(fmu)]) == 0
    assert capsys.readouterr().out.strip().endswith("0 problem(s)")


@pytest.mark.parametrize("setting, words", [
    ("controller.name=task_spac", "unknown controller 'task_spac' (close: task_space"),
    ("controller.alpha=100", "controller 'task_space' has no parameter(s) alpha"),
    ("controller.dynamics=nominl", "dynamics = 'nominl': expected one of 'none', 'nominal'; "
                                   "did you mean 'nominal'?"),
    ("controller.beta=-1", "parameter beta = -1.0: expected a finite number > 0"),
    ("controller.gamma=0.01", "gains violate eq. (25)"),
])
def test_a_controller_fmu_parameter_mistake_is_one_line(fmus, tmp_path, capsys, setting,
                                                        words):
    code = main(["run", str(SCENARIOS / "sim2_closed_loop.toml"), "--set", setting,
                 "--stop-time", "0.001", "--no-plots", "--output-dir", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("robocosim: error: controller: fmi2ExitInitializationMode")
    assert words in err[0]


def test_a_period_that_is_no_whole_number_of_steps_is_refused_before_the_run(fmus, tmp_path,
                                                                            capsys):
    """Before: the run stopped at the first sample it passed (exit 1)."""
    code = main(["run", str(SCENARIOS / "sim2_closed_loop.toml"), "--set",
                 "controller.period=1.5e-4", "--stop-time", "0.001", "--no-plots",
                 "--output-dir", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert ("the controller FMU 'controller' samples every 0.00015 s (its parameter "
            "controller.period), which is no whole number of steps") in err[0]


def test_replacing_a_component_that_is_not_there_is_refused(fmus, tmp_path, capsys):
    scenario = tmp_path / "s.toml"
    scenario.write_text((SCENARIOS / "sim2_closed_loop_python.toml").read_text()
                        .replace('system = "systems/closed_loop"',
                                 f'system = "{SYSTEM}"')
                        .replace('replaces = "controller"', 'replaces = "controler"'))
    code = main(["run", str(scenario), "--stop-time", "0.001", "--no-plots",
                 "--output-dir", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "[controller] replaces = 'controler': no component 'controler'" in err[0]
    assert "controller" in err[0].split("no component")[1]


def test_a_stage_of_every_instance_is_plain_jacobi_to_the_last_bit(fmus, jacobi_run):
    """order = [["controller", "motor", "arm"]]: one stage, everyone from t_k's outputs."""
    staged = _run("sim2_closed_loop.toml", algorithm="gauss-seidel",
                  order=[["controller", "motor", "arm"]])
    for name in PLANT + CONTROLLER:
        assert np.array_equal(staged[name], jacobi_run[name]), name


@pytest.mark.parametrize("order, words", [
    ('["controller", ["motor"]]', "must list each instance once: controller, motor, arm"),
    ('["controller", ["motor", "arm", "motor"]]', "must list each instance once"),
    ('["controller", []]', "order must be a list of names"),
])
def test_a_gauss_seidel_stage_order_that_misses_or_repeats_an_instance_is_refused(
        fmus, tmp_path, capsys, order, words):
    text = (SCENARIOS / "sim2_closed_loop_controller_first.toml").read_text()
    scenario = tmp_path / "s.toml"
    scenario.write_text(text.replace('system = "systems/closed_loop"', f'system = "{SYSTEM}"')
                        .replace('order = ["controller", ["motor", "arm"]]', f"order = {order}"))
    for command in (["check", str(scenario)],
                    ["run", str(scenario), "--stop-time", "0.001", "--no-plots",
                     "--output-dir", str(tmp_path / "o")]):
        code = main(command)
        out, err = capsys.readouterr()
        assert code >= 1 and words in out + err, (command, out, err)
        assert "Traceback" not in out + err


def test_the_native_stepper_refuses_a_stage_of_several_instances_by_name(fmus, tmp_path,
                                                                        capsys):
    code = main(["run", str(SCENARIOS / "sim2_closed_loop_controller_first.toml"),
                 "--stepper", "native", "--stop-time", "0.001", "--no-plots",
                 "--output-dir", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "one instance per Gauss-Seidel stage; use --stepper python" in err[0]


def test_the_controller_fmus_state_holds_its_memory(fmus, slave_factory):
    """fmi2GetFMUstate / SetFMUstate (step rejection) restore the held commands, the
    sample count and eq. (16)'s previous i_d: the steps after a restore repeat exactly."""
    c = slave_factory(fmus["Controller"], "controller")
    law = make_controller("task_space", H, {})
    (q1, q2), (w1, w2) = law.initial_state((0.75, 0.75))

    def step(k):
        y = (q1 + 1e-3 * k, q2, w1, w2, 1.0 + 1e-4 * k, 1.0, 0.0, 0.6, 0.1 * k, -0.1 * k)
        for name, value in zip(law.inputs, y):
            c.set_value(name, value)
        assert c.do_step(k * H, H) == 0
        return c.get_real(["u1", "u2", "i1_d"])

    for k in range(3):
        step(k)
    state = c.get_state()
    after = [step(k) for k in range(3, 6)]
    c.set_state(state)
    again = [step(k) for k in range(3, 6)]
    c.free_state(state)
    assert again == after and after[0] != after[1]


def _closed_loop_copy(tmp_path, edit=lambda text: text):
    """The closed-loop SSD in tmp_path (FMU sources made absolute), edited."""
    text = (SYSTEM / "SystemStructure.ssd").read_text()
    build = (SCENARIOS.parent / "fmus" / "build").resolve()
    folder = tmp_path / "closed_loop"
    folder.mkdir()
    (folder / "SystemStructure.ssd").write_text(
        edit(text.replace('source="../../../fmus/build/', f'source="{build.as_uri()}/')))
    return folder


def _python_scenario(tmp_path, system, extra=""):
    scenario = tmp_path / "s.toml"
    scenario.write_text((SCENARIOS / "sim2_closed_loop_python.toml").read_text()
                        .replace('system = "systems/closed_loop"', f'system = "{system}"')
                        + extra)
    return scenario


def _one_line(capsys, *args):
    code = main([*map(str, args)])
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return code, err[0]


def test_replacing_the_component_both_ways_at_once_is_refused(fmus, tmp_path, capsys):
    scenario = _python_scenario(tmp_path, SYSTEM,
                                '\n[replace]\ncontroller = "../fmus/build/Controller.fmu"\n')
    code, line = _one_line(capsys, "check", scenario)
    assert code == 2 and ("[controller] replaces = 'controller' and [replace] 'controller' "
                          "both: choose one") in line


def test_an_ssd_binding_on_the_replaced_controller_is_refused_by_name(fmus, tmp_path, capsys):
    def bind_beta(text):
        start = text.index('<ssd:Component name="controller"')
        end = text.index("</ssd:Connectors>", start) + len("</ssd:Connectors>")
        return (text[:end] + '<ssd:ParameterBindings><ssd:ParameterBinding>'
                '<ssd:ParameterValues><ssv:ParameterSet version="1.0" name="gains">'
                '<ssv:Parameters><ssv:Parameter name="beta"><ssv:Real value="50"/>'
                '</ssv:Parameter></ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
                '</ssd:ParameterBinding></ssd:ParameterBindings>' + text[end:])

    system = _closed_loop_copy(tmp_path, bind_beta)
    code, line = _one_line(capsys, "run", _python_scenario(tmp_path, system), "--stop-time",
                           "0.001", "--no-plots", "--output-dir", tmp_path / "o")
    assert code == 2 and "the SSD binds controller.beta; the Python controller takes its " \
                         "parameters from [controller] parameters" in line
    # the same SSD with the FMU: the binding is honoured (beta = 50 reaches the FMU)
    fmu_scenario = tmp_path / "f.toml"
    fmu_scenario.write_text((SCENARIOS / "sim2_closed_loop.toml").read_text()
                            .replace('system = "systems/closed_loop"', f'system = "{system}"')
                            .replace('"controller.beta" = 100.0\n', ""))
    sc = load_scenario(fmu_scenario)
    sc.stop_time = 10 * H
    law = make_controller("task_space", H, {"beta": 50.0})
    r = run_scenario(sc).results
    u, _ = law.step(0.0, tuple(float(r[n][0]) for n in law.inputs))
    assert (r["u1"][1], r["u2"][1]) == u

