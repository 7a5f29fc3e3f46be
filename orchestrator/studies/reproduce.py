"""``robocosim reproduce``: every case of the paper's Section 5, through the master.

Runs the five scenarios of ``scenarios/``, writes each run's files, the
counterparts of Figures 1-12 (``fig01_*.png`` ...), and ``reproduction.md`` /
``reproduction.json``: the paper's figures beside ours, each claim with
whether it holds, and every assumption the paper leaves open.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..common.errors import ScenarioError
from ..outputs.metrics import compute_metrics
from ..outputs.plots import (
    plot_currents,
    plot_joint_error,
    plot_path,
    plot_task_error,
    plot_voltages,
)
from ..outputs.run_files import RunFilesWriter, write_csv
from ..run.execution import run_scenario
from ..system.scenario import load_scenario
from .reference import cosim_error_mm, run_reference
from .sweep import strict_json

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "scenarios"

CASES = {
    "torque_rigid_arm": "Eq. (50): torque-based robust law on the torque-input arm",
    "torque_law_on_motors": "Eq. (51): the same law given to the motors as voltages",
    "sim1_joint_space": "Simulation 1: joint-space voltage control, eqs. (13), (16)",
    "sim1_joint_space_no_robust": "Simulation 1 without the robust term tau_rl",
    "sim2_task_space": "Simulation 2: task-space voltage control, eqs. (39), (16)",
}

FIGURES = [  # (number, case, kind, caption)
    (1, "torque_rigid_arm", "path", "End-effector position, torque law (50) on the rigid arm"),
    (2, "torque_law_on_motors", "path", "End-effector position, torque law via (51) on motors"),
    (3, "sim1_joint_space", "path", "End-effector position, Simulation 1"),
    (4, "sim1_joint_space", "task_error", "Tracking error in task space, Simulation 1"),
    (5, "sim1_joint_space", "joint_error", "Tracking error in joint space, Simulation 1"),
    (6, "sim1_joint_space", "voltages", "Control efforts, Simulation 1"),
    (7, "sim1_joint_space", "currents", "Tracking in the current loop, Simulation 1"),
    (8, "sim1_joint_space_no_robust", "path", "End-effector position without tau_rl"),
    (9, "sim2_task_space", "path", "End-effector position, Simulation 2"),
    (10, "sim2_task_space", "task_error", "Tracking error in task space, Simulation 2"),
    (11, "sim2_task_space", "voltages", "Control efforts, Simulation 2"),
    (12, "sim2_task_space", "currents", "Tracking in the current loop, Simulation 2"),
]

ASSUMPTIONS = [
    "Gravity acts along -y; elbow branch q2 > 0 in every inverse kinematics.",
    "Desired path X_d(t) = [0.8 + 0.2 cos(pi t), 1.0 + 0.2 sin(pi t)] m, t in [0, 2] s.",
    "Imperfect kinematics: both link lengths x 1.1 in q_hat_d = inv h_hat(X_d) (eq. 33) and "
    "J_hat(q_hat_d) (eqs. 32, 34-37); task feedback X = h(q) with the true lengths.",
    "D_hat = C_hat = g_hat = 0 (no knowledge of the arm dynamics): i_d = lambda S + tau.",
    "Robust terms in boundary-layer form delta S/(|S| + eps): delta_n = delta_rl = 5 A, "
    "eps_n = 0.2 rad/s; current loop delta_m = 1 V, eps_m = 0.05 A.",
    "Nominal motor parameters in eq. (16): L_hat, R_hat, Kb_hat = 0.9 x true.",
    "di_d/dt in eq. (16): backward difference over one controller period.",
    "Eq. (51): K_tau = H R^-1 = 10 N m/V; eqs. (50)/(51): beta = 100, lambda = 10 N m s/rad, "
    "delta = 50 N m.",
    "Zero initial tracking error in the space each law regulates (Sim. 1: joint space, "
    "q(0) = q_hat_d(0); the others: task space); currents start at 0.",
    "Disturbance Td = [40 sin(2 pi t), 10] N m (eq. 49) in every case.",
    "Communication step and controller period 0.1 ms, Jacobi coupling.",
    "d12 of eq. (46) in its physical form m2 (lc2^2 + l1 lc2 cos q2) + I2 (the printed form "
    "drops m2 lc2^2).",
    "Joint error is measured against q_hat_d (the joint loop's reference).",
]


def _figure(n, kind, r, path, caption):
    title = f"Fig. {n}: {caption}"
    if kind == "path":
        return plot_path(r, path, title)
    if kind == "task_error":
        return plot_task_error(r, path, title)
    if kind == "joint_error":
        return plot_joint_error(r, path, title)
    if kind == "voltages":
        return plot_voltages(r, path, title)
    return plot_currents(r, path, title)


def evaluate_claims(m: dict) -> list[dict]:
    """The paper's statements of Section 5 against our metrics (a metric a run could not
    give is NaN here: every comparison with it is false, so its claim does not hold)."""
    m = {case: {k: (math.nan if v is None else v) for k, v in values.items()}
         for case, values in m.items()}
    s1, s1n, s2 = m["sim1_joint_space"], m["sim1_joint_space_no_robust"], m["sim2_task_space"]
    t50, t51 = m["torque_rigid_arm"], m["torque_law_on_motors"]

    def worst(*values):  # max() would drop a NaN that comes second
        return math.nan if any(math.isnan(v) for v in values) else max(values)

    late_current_error = worst(s1["max_current_error_after_50ms_A"],
                               s2["max_current_error_after_50ms_A"])

    def claim(text, paper, ours, holds):
        return {"claim": text, "paper": paper, "ours": ours, "holds": bool(holds)}

    return [
        claim("Sim. 1 maximum task-space error (within 10 %)", "135 mm",
              f"{s1['max_task_error_mm']:.1f} mm", abs(s1["max_task_error_mm"] - 135) <= 13.5),
        claim("Sim. 1 joint error negligible (a few mrad at most)", "1.05 (printed mm; mrad)",
              f"{s1['max_joint_error_mrad']:.2f} mrad", s1["max_joint_error_mrad"] <= 5.0),
        claim("Sim. 1 task-space error stays large, about 0.0909 |X_d| (98-135 mm on this "
              "path), from the imperfect transformation", "Fig. 4",
              f"{s1['min_task_error_mm']:.1f} to {s1['max_task_error_mm']:.1f} mm",
              s1["min_task_error_mm"] > 90.0),
        claim("Sim. 2 tracks far better than Sim. 1 (max error at least 5x smaller)", "Fig. 10",
              f"{s2['max_task_error_mm']:.2f} mm vs {s1['max_task_error_mm']:.1f} mm",
              5 * s2["max_task_error_mm"] <= s1["max_task_error_mm"]),
        claim("Sim. 2 converges (rms error of the 2nd second below the 1st)", "Fig. 10",
              f"{s2['rms_task_error_first_half_mm']:.2f} -> "
              f"{s2['rms_task_error_second_half_mm']:.2f} mm",
              s2["rms_task_error_second_half_mm"] < s2["rms_task_error_first_half_mm"]),
        claim("Torque law (50) on the rigid arm converges smoothly", "Fig. 1",
              f"max {t50['max_task_error_mm']:.1f} mm, final {t50['final_task_error_mm']:.2f} mm",
              t50["completed"] and t50["final_task_error_mm"] < t50["max_task_error_mm"]),
        claim("Torque law via (51) fails on the electric arm (>= 10x Sim. 2's error)",
              "Fig. 2", f"max {t51['max_task_error_mm']:.0f} mm" if t51["completed"]
              else f"diverged: {t51['stop_reason']}",
              (not t51["completed"]) or t51["max_task_error_mm"]
              >= 10 * s2["max_task_error_mm"]),
        claim("Removing tau_rl degrades Sim. 1's joint tracking", "Fig. 8",
              f"{s1n['max_joint_error_mrad']:.2f} vs {s1['max_joint_error_mrad']:.2f} mrad",
              s1n["max_joint_error_mrad"] > s1["max_joint_error_mrad"]),
        claim("Voltages and currents bounded (Sims. 1, 2)", "Figs. 6, 7, 11, 12",
              f"|u| <= {worst(s1['max_voltage_V'], s2['max_voltage_V']):.0f} V, "
              f"|i| <= {worst(s1['max_current_A'], s2['max_current_A']):.2f} A",
              s1["completed"] and s2["completed"] and worst(s1["max_current_A"],
                                                            s2["max_current_A"]) < 20),
        claim("Current tracking error small after the first 50 ms (< 0.1 A)", "Figs. 7, 12",
              f"{late_current_error:.3f} A", late_current_error < 0.1),
    ]


STUDY_STEPS = (1e-4, 2e-4, 3e-4, 5e-4)  # s: NOTES.md asks for the effect of larger steps


def step_study(scenario_dir: Path) -> list[dict]:
    """Simulations 1 and 2 with the step (and controller period) made larger."""
    rows = []
    for case in ("sim1_joint_space", "sim2_task_space"):
        for h in STUDY_STEPS:
            sc = load_scenario(scenario_dir / f"{case}.toml").copy(step_size=h,
                                                                  controller_period=h)
            m = compute_metrics(run_scenario(sc))
            rows.append({"case": case, "step_s": h, "completed": m["completed"],
                         "max_task_error_mm": m["max_task_error_mm"],
                         "max_voltage_V": m["max_voltage_V"],
                         "max_current_error_after_50ms_A": m["max_current_error_after_50ms_A"]})
    return rows


def _markdown(claims, metrics, figures, cosim_error, study=()) -> str:
    lines = ["# Reproduction of Section 5", "",
             "Produced by `robocosim reproduce`; every number below comes from that run.", "",
             "| claim | paper | robocosim | holds |", "|---|---|---|---|"]
    def cell(text):  # a | inside a cell would end it
        return str(text).replace("|", "\\|")

    lines += [f"| {cell(c['claim'])} | {cell(c['paper'])} | {cell(c['ours'])} | "
              f"{'yes' if c['holds'] else 'NO'} |" for c in claims]
    lines += ["", f"Co-simulation error of Simulation 2 against the monolithic reference "
                  f"(max |X_cosim - X_ref|): {cosim_error:.4f} mm.", "",
              "## Metrics per case", "",
              "| case | max task error [mm] | rms [mm] | max joint error [mrad] | max abs u [V] "
              "| max abs i [A] | completed |", "|---|---|---|---|---|---|---|"]
    for case, m in metrics.items():
        def f(key, fmt=".2f", m=m):
            v = m.get(key)
            return "-" if v is None else format(v, fmt)

        lines.append(f"| {case} | {f('max_task_error_mm')} | {f('rms_task_error_mm')} | "
                     f"{f('max_joint_error_mrad')} | {f('max_voltage_V', '.1f')} | "
                     f"{f('max_current_A')} | {m['completed']} |")
    if study:
        lines += ["", "## The communication step (NOTES.md: report the effect of larger values)",
                  "", "Step and controller period together; Jacobi. `robocosim sweep` goes "
                  "further (bisection of the largest stable step).", "",
                  "| case | step [ms] | max task error [mm] | max abs u [V] | "
                  "max current error after 50 ms [A] |", "|---|---|---|---|---|"]
        for r in study:
            def g(key, fmt, r=r):
                v = r[key]
                return "-" if v is None else format(v, fmt)

            lines.append(f"| {r['case']} | {1e3 * r['step_s']:g} | {g('max_task_error_mm', '.2f')}"
                         f" | {g('max_voltage_V', '.1f')} | "
                         f"{g('max_current_error_after_50ms_A', '.3f')} |")
    lines += ["", "## Figures", ""]
    lines += [f"- Fig. {n}: `{p.name}`" for n, p in figures]
    lines += ["", "## Assumptions (where the paper is silent; ../shared/paper/NOTES.md)", ""]
    lines += [f"- {a}" for a in ASSUMPTIONS]
    return "\n".join(lines) + "\n"


def _mm(value) -> str:
    return "-" if value is None else f"{value:.2f} mm"


def load_cases(scenario_dir: Path) -> dict:
    """The five scenarios, every one read and checked before the first run."""
    if not scenario_dir.is_dir():
        raise ScenarioError(f"--scenarios {scenario_dir}: folder not found")
    missing = [f"{case}.toml" for case in CASES if not (scenario_dir / f"{case}.toml").exists()]
    if missing:
        raise ScenarioError(f"--scenarios {scenario_dir}: missing {', '.join(missing)} (the "
                            "folder holds the five scenarios of Section 5)")
    return {case: load_scenario(scenario_dir / f"{case}.toml") for case in CASES}


def reproduce(output_dir, scenario_dir: Path | None = None, log=print) -> int:
    from ..outputs.run_folder import output_folder

    out = output_folder(output_dir)
    scenario_dir = Path(scenario_dir or SCENARIO_DIR)
    scenarios = load_cases(scenario_dir)
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"--output-dir {out}: is a file, not a folder")
    out.mkdir(parents=True, exist_ok=True)
    metrics, results = {}, {}
    for case, text in CASES.items():
        result = run_scenario(scenarios[case], [RunFilesWriter(out / case)])
        metrics[case], results[case] = compute_metrics(result), result.results
        log(f"{case:<28} {text}: max task error "
            f"{_mm(metrics[case]['max_task_error_mm'])}, completed {result.completed}")
    sim2 = scenarios["sim2_task_space"]
    reference = run_reference(sim2)
    write_csv(out / "sim2_task_space" / "reference.csv", reference)
    cosim_error = cosim_error_mm(results["sim2_task_space"], reference)
    metrics["sim2_task_space"]["cosim_error_mm"] = cosim_error
    figures = []
    for n, case, kind, caption in FIGURES:
        path = out / f"fig{n:02d}_{case}_{kind}.png"
        figures.append((n, _figure(n, kind, results[case], path, caption)))
    claims = evaluate_claims(metrics)
    study = step_study(scenario_dir)
    report = {"claims": claims, "metrics": metrics, "cosim_error_mm": cosim_error,
              "step_study": study, "assumptions": ASSUMPTIONS,
              "figures": {f"fig{n:02d}": p.name for n, p in figures}}
    (out / "reproduction.json").write_text(strict_json(report))
    (out / "reproduction.md").write_text(_markdown(claims, metrics, figures, cosim_error,
                                                   study))
    for c in claims:
        log(f"  [{'ok' if c['holds'] else 'NO'}] {c['claim']}: paper {c['paper']}, "
            f"ours {c['ours']}")
    log(f"written: {out / 'reproduction.md'}, {out / 'reproduction.json'}, 12 figures")
    return 0 if all(c["holds"] for c in claims) else 1
