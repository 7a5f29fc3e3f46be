"""What a report says first: the summary table of an output folder (the key numbers with
the verdict) and how to read each figure robocosim draws."""

from __future__ import annotations

from pathlib import Path

#: each figure robocosim draws, what it shows and how to read it
FIGURE_READING = {
    "task_space_path.png": "the end effector's path X (solid) against the desired path "
    "X_d (dashed) in the plane; the paper's Figs. 1-3, 8, 9.",
    "task_error.png": "|X_d - X| in mm against time: the true tracking error of the arm "
    "(the paper's Figs. 4, 10).",
    "joint_error.png": "|q\u0302_d - q| in mrad against time, against the controller's joint "
    "reference q\u0302_d (eq. 33: the inverse kinematics of the controller's model arm). With "
    "imperfect kinematics (Simulation 2's model arm is 1.1 times longer) q\u0302_d is not the "
    "true arm's q_d, so this error stays large while the task error is small; it shows "
    "how far the joints are from the model's reference, not a tracking failure.",
    "voltages.png": "the commands u1, u2: top, the whole run with the verdict's voltage "
    "threshold (dashed red); below, the run after the first 50 ms, scaled to what follows "
    "the start-up spike. A band of fast oscillation is an unstable loop.",
    "currents.png": "the motor currents against the desired currents; below, |i - i_d| "
    "with the verdict's threshold (dashed red) after the first 50 ms (the grey start-up "
    "is not judged). A current loop that oscillates shows here first.",
    "torques.png": "the joint torques against time.",
    "stability_map.png": "one square per run at its step (log axis), in its "
    "configuration's row, coloured by the run's verdict (green stable, red unstable, grey "
    "not judged, white could not start); the black bar is the configuration's maximum "
    "stable step, the headline of the summary table. Every green square lies left of its "
    "bar and every red one right of it.",
    "task_error_vs_step.png": "the largest task error of each run against its step "
    "(log-log), one line per configuration; black crosses mark runs the verdict calls "
    "unstable (a task error can stay small while the current loop oscillates); the "
    "dashed line is the threshold.",
    "current_error_vs_step.png": "the largest current error after the first 50 ms against "
    "the step; the dashed line is the verdict's threshold (1 A by default), black crosses "
    "mark unstable runs. The clearest picture of the current loop's instability.",
    "voltage_vs_step.png": "the largest |u| of each run against its step, the threshold "
    "dashed, unstable runs crossed.",
    "margin_vs_step.png": "the stability margin (minus the growth rate of a small kick, "
    "1/s; > 0 stable) against the step; the dotted vertical is the maximum stable step; "
    "triangles at the bottom are runs without a margin (red: oscillating or failed, so "
    "unstable; grey: not measured).",
    "max_stable_step_vs_period.png": "the maximum stable step against the controller "
    "period (drawn only when the sweep has a controller-period axis); the monolithic "
    "reference's limit dashed.",
    "margins_vs_step.png": "the robustness margin (the largest value of the varied "
    "parameter that still meets the criterion, stability included) against the step.",
    "monte_carlo_band.png": "the quantiles of the error over the Monte Carlo samples, and "
    "the fraction meeting the criterion, against the step.",
    "front.png": "the best error over the design grid among the runs meeting the "
    "criterion, against the step.",
}

RUN_KEYS = (("max_task_error_mm", "max task error [mm]"),
            ("rms_task_error_mm", "rms task error [mm]"),
            ("max_voltage_V", "max |u| [V]"),
            ("max_current_error_after_50ms_A", "max |i - i_d| after 50 ms [A]"),
            ("stability_margin", "stability margin [1/s]"),
            ("cosim_error_mm", "co-simulation error vs reference [mm]"),
            ("max_joint_error_mrad", "max |q\u0302_d - q| [mrad] (vs the controller's q\u0302_d)"),
            ("steps", "steps"), ("wall_time_s", "wall time [s]"))


def _verdict(metrics: dict) -> tuple[str, str]:
    from .verdict import judge, verdict_cell

    if "stable" not in metrics:  # an older folder: judged now, from its numbers
        v = judge(metrics)
        return verdict_cell(v.stable), v.reason + " (judged by the report)"
    return verdict_cell(metrics["stable"]), str(metrics.get("stability_reason") or "")


def summary_rows(folder: Path, kind: str, read_json, read_csv):
    """(header, rows, note) of the folder's summary table."""
    if kind == "run" or (folder / "metrics.json").exists() and kind == "output folder":
        m = read_json(folder / "metrics.json")
        if not isinstance(m, dict):  # absent, or a file that is not a JSON object
            return [], [], ("metrics.json is not a JSON object (malformed or cut short): no "
                            "summary" if (folder / "metrics.json").is_file()
                            else "no metrics.json")
        word, reason = _verdict(m)
        rows = [["verdict", word.upper() if word == "unstable" else word], ["why", reason]]
        rows += [[label, m[k]] for k, label in RUN_KEYS if m.get(k) is not None]
        if not m.get("completed", True):
            rows.insert(1, ["stopped", m.get("stop_reason")])
        return ["", "value"], rows, ""
    if kind == "sweep":
        rows = read_csv(folder / "max_stable_step.csv")
        runs = [r for r in read_csv(folder / "runs.csv") if r.get("phase") != "root"]
        unstable = sum(r.get("stable") == "False" for r in runs)
        out = [[r.get("configuration"), r.get("max_stable_step_text"),
                r.get("limited_by", ""), r.get("stable_step_vs_jacobi_zoh") or "-",
                r.get("stable_step_vs_monolithic") or "-"] for r in rows]
        return (["configuration", "max stable step [s]", "limited by", "x jacobi/zoh",
                 "x monolithic"], out,
                f"{len(runs)} run(s) in runs.csv (besides the margin's root runs), "
                f"{unstable} judged UNSTABLE (the verdict of "
                "orchestrator/outputs/verdict.py: thresholds, then the margin)")
    if kind == "robustness study":
        rows = read_csv(folder / "margins.csv")
        study = read_json(folder / "study.json") or {}
        crit = " and ".join(study.get("criterion") or [])
        out = [[r.get("step_size"), f"{r.get('algorithm')}/{r.get('coupling')}",
                r.get("parameter"), r.get("margin"), r.get("limited_by", "")]
               for r in rows]
        mc = read_csv(folder / "monte_carlo.csv")
        out += [[r.get("step_size"), f"{r.get('algorithm')}/{r.get('coupling')}",
                 "Monte Carlo", f"{float(r.get('fraction_meeting') or 0):.0%} meet it", ""]
                for r in mc]
        return (["step [s]", "algorithm", "parameter", "margin", "limited by"], out,
                f"criterion: {crit}" + (" (stability NOT required: "
                                        "--criterion-ignores-stability)"
                                        if study.get("criterion_ignores_stability") else ""))
    if kind == "reproduction of Section 5":
        rep = read_json(folder / "reproduction.json") or {}
        out = []
        for case, m in (rep.get("metrics") or {}).items():
            word, reason = _verdict(m)
            out.append([case, word.upper() if word == "unstable" else word,
                        m.get("max_task_error_mm"), m.get("max_voltage_V"), reason])
        out += [[c.get("claim"), "holds" if c.get("holds") else "DOES NOT HOLD",
                 c.get("paper"), c.get("ours"), ""] for c in rep.get("claims") or []]
        return ["case / claim", "verdict", "max task error [mm] / paper",
                "max |u| [V] / ours", "why"], out, ""
    return [], [], ""
