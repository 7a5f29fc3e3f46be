"""`robocosim report DIR`: one self-contained HTML page of any output folder.

A run's, a sweep's, a robustness study's or a reproduction's folder. The page leads with
its answer: what ran (scenario, system, FMUs, step, algorithm, controller, what was set),
a summary table of the key numbers with the verdict (orchestrator/outputs/verdict.py), "Reading
it" (what each figure shows), the figures (PNG, embedded as base64: the page needs no
other file), then the details: the scenario's text, every table fitted to the page (a
recording downsampled, a wide file's key columns, the file linked), the provenance
(run.json, metrics.json and every other JSON, folded). Subfolders (a reproduction's runs)
get a section each.
Every text put in the page is escaped: a file name or cell holding ``<script>`` shows as
text.
"""

from __future__ import annotations

import base64
import csv
import datetime
import html
import json
from pathlib import Path

from ..common.errors import RobocosimError

REPORT_NAME = "report.html"
MAX_TABLE_ROWS = 200
#: a recording (results.csv) is shown downsampled to this many rows, the file linked
DOWNSAMPLED_ROWS = 21
RECORDINGS = ("results.csv", "reference.csv")
#: a wider table shows these columns (where it has them), the file linked
MAX_TABLE_COLUMNS = 10
KEY_COLUMNS = ("time", "x", "y", "x_d", "y_d", "u1", "u2", "i1", "i2", "q1", "q2",
               "configuration", "max_stable_step_text", "parameter", "margin", "limited_by",
               "step_size", "algorithm", "coupling", "controller_period", "params", "phase",
               "status", "stable", "stability_reason", "stability_margin",
               "max_task_error_mm", "max_voltage_V", "max_current_error_after_50ms_A")
MAX_DEPTH = 2  # the folder and two levels of subfolders (a reproduction's cases)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
KINDS = (("study.json", "robustness study"), ("max_stable_step.json", "sweep"),
         ("reproduction.json", "reproduction of Section 5"), ("run.json", "run"))

STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1100px; color: #222;
       background: #fff; }
h1 { font-size: 1.5em; } h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; }
h3 { font-size: 1.05em; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.85em; color: #555; }
table { border-collapse: collapse; font-size: 0.8em; margin: 0.5em 0; }
table { width: 100%; table-layout: fixed; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right;
         overflow-wrap: anywhere; word-break: break-word; }
th { background: #f0f0f0; } td.text { text-align: left; }
table.kv { width: auto; max-width: 100%; table-layout: auto; } table.kv th { text-align: left; }
#summary { font-size: 0.9em; } #summary td.bad { color: #b00; font-weight: bold; }
details { margin: 0.3em 0; }
pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; font-size: 0.8em; }
.note { color: #555; font-size: 0.85em; }
"""


def esc(text) -> str:
    return html.escape(str(text), quote=True)


def kind_of(folder: Path) -> str:
    for name, kind in KINDS:
        if (folder / name).exists():
            return kind
    return "output folder"


def write_report(folder: Path, scenario: Path | None = None) -> Path:
    """DIR/report.html for `folder`; the scenario's text from `scenario` when given, else
    from what the folder records (study.json, run.json)."""
    from .run_folder import output_folder

    folder = output_folder(folder, "robocosim report")  # not /, ~, /tmp: it reads it all
    if not folder.is_dir():
        raise RobocosimError(f"{folder}: not a folder (robocosim report takes an output "
                             "folder of run, sweep, robustness or reproduce)")
    if scenario is not None and not Path(scenario).is_file():
        raise RobocosimError(f"--scenario {scenario}: file not found")
    if scenario is not None and Path(scenario).suffix.lower() != ".toml":
        raise RobocosimError(f"--scenario {scenario}: not a scenario (.toml)")
    if not any(p.is_file() for p in folder.iterdir()):
        what = "an empty folder" if not any(folder.iterdir()) else "no files in it"
        raise RobocosimError(f"{folder}: {what} (robocosim report takes an output folder "
                             "of run, sweep, robustness or reproduce)")
    kind = kind_of(folder)
    results = ("results.csv", "results.npz", "metrics.json", "runs.csv")
    if kind == "output folder" and not any((folder / n).is_file() for n in results):
        raise RobocosimError(f"{folder}: holds no results of robocosim (none of "
                             f"{', '.join(marker for marker, _kind in KINDS)}, "
                             f"{', '.join(results)}); robocosim report takes an output "
                             "folder of run, sweep, robustness or reproduce")
    ran = what_ran(folder, kind)
    name = ran.get("scenario name") or folder.resolve().name
    parts = [f"<h1>{esc(kind)}: {esc(name)}</h1>",
             f"<p class='note'>{esc(folder.resolve())}; report written "
             f"{esc(datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC'))} by "
             f"robocosim {esc(_version())}</p>"]
    parts += ["<h2 id='what-ran'>What ran</h2>", _kv_table(ran, "what-ran-table")]
    parts += ["<h2 id='summary-heading'>Summary</h2>", summary_table(folder, kind)]
    parts += _how_to_read(folder)
    pngs = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() == ".png")
    if pngs:
        parts.append("<h2 id='figures'>Figures</h2>")
        parts += [_figure(folder, p) for p in pngs]
    parts.append("<h2 id='details'>Details</h2>")
    text, source = _scenario_text(folder, scenario)
    parts.append("<h3>Scenario</h3>")
    parts.append(f"<p class='note'>{esc(source)}</p>" + (f"<pre>{esc(text)}</pre>"
                                                           if text else ""))
    for sub in _folders(folder):
        parts.append(_section(folder, sub))
    page = ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<title>{esc(kind)}: {esc(name)}</title>"
            f"<style>{STYLE}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n")
    path = folder / REPORT_NAME
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(path)
    return path


def _how_to_read(folder: Path) -> list[str]:
    """What each figure shows and how to read it (FIGURE_READING), and what the study's
    numbers mean, as it says itself (study.json's *_means)."""
    from .report_reading import FIGURE_READING

    study = _json(folder / "study.json") or _json(folder / "max_stable_step.json")
    said = []
    if isinstance(study, dict):
        said = [(k[:-len("_means")].replace("_", " ") + " means", v)
                for k, v in study.items() if k.endswith("_means") and isinstance(v, str)]
        if study.get("criterion"):
            said.insert(0, ("criterion", " and ".join(map(str, study["criterion"]))))
        if study.get("criterion_ignores_stability"):
            said.insert(1, ("--criterion-ignores-stability", "given: a run meets the "
                            "criterion without being judged stable; a margin here may "
                            "certify an unstable loop"))
    names = sorted({p.name for p in folder.rglob("*.png")})
    said += [(n, FIGURE_READING[n]) for n in names if n in FIGURE_READING]
    if not said:
        return []
    return ["<h2 id='reading'>Reading it</h2><ul>"] + [
        f"<li><b>{esc(k)}</b>: {esc(v)}</li>" for k, v in said] + ["</ul>"]


def what_ran(folder: Path, kind: str) -> dict:
    """What ran, from what the folder records (run.json, max_stable_step.json,
    study.json): scenario, system, FMUs, step, algorithm, controller, what was set."""
    run = _json(folder / "run.json")
    if kind == "run" and isinstance(run, dict):
        ctl = run.get("controller") or {}
        return {"scenario name": run.get("name"), "scenario": run.get("scenario"),
                "system": run.get("system"),
                "FMUs": ", ".join(f"{k}: {Path(v).name}" for k, v in
                                  (run.get("fmus") or {}).items()),
                "step": f"{fmt(run.get('step_size_s'))} s",
                "algorithm": f"{run.get('algorithm')} ({run.get('coupling')})",
                "controller": (f"{ctl.get('name')} every {fmt(run.get('controller_period_s'))}"
                               " s" if ctl else "none in the master"),
                "time": f"{fmt(run.get('start_time_s'))} to {fmt(run.get('stop_time_s'))} s",
                "start values set": ", ".join(f"{k}={fmt(v)}" for k, v in
                                              (run.get("start_values") or {}).items()),
                "stepper": run.get("stepper")}
    for name in ("max_stable_step.json", "study.json"):
        study = _json(folder / name)
        if not isinstance(study, dict) or "scenario" not in study:
            continue
        a = study.get("as_run") or study
        out = {"scenario name": a.get("name") or Path(str(study["scenario"])).stem,
               "scenario": study["scenario"]}
        for key in ("system", "fmus", "stop_time", "stop_time_as_run", "step_sizes",
                    "algorithms", "couplings", "controllers", "controller_periods", "params",
                    "vary", "criterion", "samples", "seed", "front", "reference"):
            v = a.get(key, study.get(key))
            if v not in (None, [], {}, "", False):
                out[key.replace("_", " ")] = _plain(v)
        return out
    return {}


def _plain(v) -> str:
    if isinstance(v, dict):
        return ", ".join(f"{k}: {_plain(x)}" for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return ", ".join(_plain(x) for x in v)
    return fmt(v)


def fmt(v) -> str:
    """A number to 4 significant digits (0.0006000000000000001 -> 0.0006), else the text."""
    if isinstance(v, bool) or v is None:
        return "" if v is None else str(v)
    if isinstance(v, (int, float)):
        return f"{v:.4g}" if isinstance(v, float) else str(v)
    text = str(v)
    try:
        x = float(text)
    except ValueError:
        return text
    if text.lstrip("-").isdigit():  # a whole number stays as written (a count, a seed)
        return text
    return f"{x:.4g}"


def _kv_table(items: dict, ident: str) -> str:
    rows = "".join(f"<tr><th>{esc(k)}</th><td class='text'>{esc(v)}</td></tr>"
                   for k, v in items.items() if v not in (None, ""))
    if not rows:
        return "<p class='note'>the folder does not record what ran</p>"
    return f"<table id='{ident}' class='kv'>{rows}</table>"


def summary_table(folder: Path, kind: str) -> str:
    """The key numbers with the verdict: a run's metrics.json, a sweep's max_stable_step
    rows, a robustness study's margins, a reproduction's claims."""
    from .report_reading import summary_rows

    header, rows, note = summary_rows(folder, kind, _json, _csv_rows)
    if not rows:
        return f"<p class='note'>{esc(note or 'no summary: the folder holds no result')}</p>"
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = "\n".join("<tr>" + "".join(
        f"<td class='{'bad' if str(c).startswith('UNSTABLE') else 'text'}'>{esc(fmt(c))}"
        "</td>" for c in r) + "</tr>" for r in rows)
    return (f"<table id='summary'><thead><tr>{head}</tr></thead><tbody>\n{body}\n"
            "</tbody></table>" + (f"<p class='note'>{esc(note)}</p>" if note else ""))


def _csv_rows(path: Path) -> list[dict]:
    try:
        with path.open(encoding="utf-8", newline="") as f:
            return list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error):
        return []


def _version() -> str:
    from robocosim import __version__

    return __version__


def _folders(root: Path) -> list[Path]:
    out = [root]
    for depth in range(1, MAX_DEPTH + 1):
        out += sorted(p for p in root.glob("/".join(["*"] * depth))
                      if p.is_dir() and not p.name.startswith("."))
    return out


def _scenario_text(folder: Path, scenario: Path | None) -> tuple[str, str]:
    if scenario is not None:
        return _read(Path(scenario)), f"scenario file {scenario}"
    for name in ("study.json", "max_stable_step.json"):
        study = _json(folder / name)
        if isinstance(study, dict) and study.get("scenario_text"):
            a = study.get("as_run") or {}
            stop = a.get("stop_time", study.get("stop_time_as_run"))
            return study["scenario_text"], (
                f"scenario {study.get('scenario')} as the study read it ({name}); what the "
                "study set over it is under What ran"
                + (f"; its runs ended at stop_time = {stop:g} s" if isinstance(
                    stop, (int, float)) else ""))
    run = _json(folder / "run.json")
    if isinstance(run, dict) and run.get("scenario"):
        path = Path(run["scenario"])
        if path.is_file():
            return _read(path), (f"scenario {path} (named by run.json; its file as it is now: "
                                 "run.json's digests say what ran)")
        return "", f"scenario {path} (named by run.json; the file is no longer there)"
    return "", ("the folder does not record its scenario (a sweep's runs.csv holds its "
                "inputs' digest); robocosim report DIR --scenario FILE shows one")


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        return f"(cannot be read: {err})"


def _json(path: Path):
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


def _section(root: Path, folder: Path) -> str:
    rel = "." if folder == root else str(folder.relative_to(root))
    files = sorted(p for p in folder.iterdir() if p.is_file() and not p.name.startswith("."))
    pngs = [p for p in files if p.suffix.lower() == ".png"]
    csvs = [p for p in files if p.suffix.lower() == ".csv"]
    texts = [p for p in files if p.suffix.lower() in (".json", ".md")]
    if not (pngs or csvs or texts):
        return ""
    if folder == root:
        pngs = []  # shown under Figures
    out = [f"<h3>{esc(rel if folder != root else 'Files of this folder')}</h3>"]
    if folder != root and (folder / "metrics.json").exists():
        out.append(summary_table(folder, "run"))
    if pngs:
        out.append("<h4>Figures</h4>")
        out += [_figure(root, p) for p in pngs]
    if csvs:
        out.append("<h4>Tables</h4>")
        out += [_table(root, p) for p in csvs]
    if texts:
        out.append("<h4>Provenance and notes</h4>")
        out += [_text(root, p) for p in texts]
    return "\n".join(out)


def _figure(root: Path, path: Path) -> str:
    data = path.read_bytes()
    name = esc(path.relative_to(root))
    if not data.startswith(PNG_MAGIC):
        return f"<p class='note'>{name}: not a PNG image, left out</p>"
    encoded = base64.b64encode(data).decode("ascii")
    return (f"<figure><img alt='{name}' src='data:image/png;base64,{encoded}'>"
            f"<figcaption>{name}</figcaption></figure>")


def _table(root: Path, path: Path) -> str:
    """A CSV as a table that fits the page: its rows (at most MAX_TABLE_ROWS, a long
    recording downsampled to DOWNSAMPLED_ROWS evenly spaced rows), its columns (at most
    MAX_TABLE_COLUMNS: the key ones of a wide file, the file linked), numbers to 4
    significant digits."""
    name = esc(path.relative_to(root))
    link = f"<a href='{esc(path.relative_to(root).as_posix())}'>{name}</a>"
    try:
        with path.open(encoding="utf-8", newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            rows = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        return f"<p class='note'>{name}: cannot be read as CSV ({esc(err)})</p>"
    if header is None:
        return f"<p class='note'>{name}: empty</p>"
    total = len(rows)
    if path.name in RECORDINGS and total > DOWNSAMPLED_ROWS:
        step = (total - 1) / (DOWNSAMPLED_ROWS - 1)
        rows = [rows[round(k * step)] for k in range(DOWNSAMPLED_ROWS)]
        shown = (f"{total} rows, {DOWNSAMPLED_ROWS} shown evenly spaced (the file has "
                 "them all)")
    elif total > MAX_TABLE_ROWS:
        rows = rows[:MAX_TABLE_ROWS]
        shown = f"the first {MAX_TABLE_ROWS} of {total} rows (the file has them all)"
    else:
        shown = f"{total} row(s)"
    keep = list(range(len(header)))
    if len(header) > MAX_TABLE_COLUMNS:
        key = [j for j, h in enumerate(header) if h in KEY_COLUMNS]
        keep = (key or keep)[:MAX_TABLE_COLUMNS]
        shown += f"; {len(keep)} of its {len(header)} columns"
    head = "".join(f"<th>{esc(header[j])}</th>" for j in keep)
    body = "\n".join("<tr>" + "".join(f"<td>{esc(fmt(r[j]) if j < len(r) else '')}</td>"
                                      for j in keep) + "</tr>" for r in rows)
    return (f"<p><b>{link}</b> <span class='note'>{shown}</span></p>"
            f"<table><thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table>")


def _text(root: Path, path: Path) -> str:
    name = esc(path.relative_to(root))
    text = _read(path)
    if path.suffix.lower() == ".json":
        data = _json(path)
        if isinstance(data, dict) and "scenario_text" in data:  # shown above already
            data = {k: v for k, v in data.items() if k != "scenario_text"}
        if data is not None:
            text = json.dumps(data, indent=2)
    return f"<details><summary><b>{name}</b></summary><pre>{esc(text)}</pre></details>"


def try_write_report(folder: Path, scenario: Path | None = None) -> None:
    """write_report for a command that has done its work: a report that fails is a
    warning, never the command's failure."""
    import sys

    try:
        print(f"written: {write_report(folder, scenario)}")
    except Exception as err:
        print(f"robocosim: warning: report.html not written: {err}", file=sys.stderr)
