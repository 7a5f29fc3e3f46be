"""`robocosim report DIR`: one self-contained HTML page of any output folder.

A run's, a sweep's, a robustness study's or a reproduction's folder: every figure
(PNG, embedded as base64: the page needs no other file), every table (CSV rendered, the
first MAX_TABLE_ROWS rows of a long one, saying so), the scenario (the text the folder
records, or the file given), the provenance (run.json, metrics.json and every other
JSON, Markdown notes as text). Subfolders (a reproduction's runs) get a section each.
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
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right; white-space: nowrap; }
th { background: #f0f0f0; } .wide { overflow-x: auto; max-width: 100%; }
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
    parts = [f"<h1>{esc(kind_of(folder))}: {esc(folder.resolve().name)}</h1>",
             f"<p class='note'>{esc(folder.resolve())}; report written "
             f"{esc(datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC'))} by "
             f"robocosim {esc(_version())}</p>"]
    parts += _how_to_read(folder)
    text, source = _scenario_text(folder, scenario)
    parts.append("<h2>Scenario</h2>")
    parts.append(f"<p class='note'>{esc(source)}</p>" + (f"<pre>{esc(text)}</pre>"
                                                           if text else ""))
    for sub in _folders(folder):
        parts.append(_section(folder, sub))
    page = ("<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<title>{esc(kind_of(folder))}: {esc(folder.resolve().name)}</title>"
            f"<style>{STYLE}</style></head><body>\n" + "\n".join(parts) + "\n</body></html>\n")
    path = folder / REPORT_NAME
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(path)
    return path


def _how_to_read(folder: Path) -> list[str]:
    """What the study's numbers mean, as it says itself (study.json's *_means)."""
    study = _json(folder / "study.json")
    if not isinstance(study, dict):
        return []
    said = [(k[:-len("_means")].replace("_", " ") + " means", v) for k, v in study.items()
            if k.endswith("_means") and isinstance(v, str)]
    if study.get("criterion"):
        said.insert(0, ("criterion", " and ".join(map(str, study["criterion"]))))
    return ["<h2>Reading it</h2><ul>"] + [f"<li><b>{esc(k)}</b>: {esc(v)}</li>"
                                           for k, v in said] + ["</ul>"]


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
    study = _json(folder / "study.json")
    if isinstance(study, dict) and study.get("scenario_text"):
        return study["scenario_text"], (f"scenario {study.get('scenario')} as the study read "
                                        "it (study.json)")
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
    out = [f"<h2>{esc(rel if folder != root else 'This folder')}</h2>"]
    if pngs:
        out.append("<h3>Figures</h3>")
        out += [_figure(root, p) for p in pngs]
    if csvs:
        out.append("<h3>Tables</h3>")
        out += [_table(root, p) for p in csvs]
    if texts:
        out.append("<h3>Provenance and notes</h3>")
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
    name = esc(path.relative_to(root))
    try:
        with path.open(encoding="utf-8", newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            rows, total = [], 0
            for row in reader:
                total += 1
                if total <= MAX_TABLE_ROWS:
                    rows.append(row)
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        return f"<p class='note'>{name}: cannot be read as CSV ({esc(err)})</p>"
    if header is None:
        return f"<p class='note'>{name}: empty</p>"
    shown = (f"{total} row(s)" if total <= MAX_TABLE_ROWS else
             f"the first {MAX_TABLE_ROWS} of {total} rows (the file has them all)")
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = "\n".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>"
                     for r in rows)
    return (f"<p><b>{name}</b> <span class='note'>{shown}</span></p><div class='wide'>"
            f"<table><thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table></div>")


def _text(root: Path, path: Path) -> str:
    name = esc(path.relative_to(root))
    text = _read(path)
    if path.suffix.lower() == ".json":
        data = _json(path)
        if isinstance(data, dict) and "scenario_text" in data:  # shown above already
            data = {k: v for k, v in data.items() if k != "scenario_text"}
        if data is not None:
            text = json.dumps(data, indent=2)
    return f"<p><b>{name}</b></p><pre>{esc(text)}</pre>"


def try_write_report(folder: Path, scenario: Path | None = None) -> None:
    """write_report for a command that has done its work: a report that fails is a
    warning, never the command's failure."""
    import sys

    try:
        print(f"written: {write_report(folder, scenario)}")
    except Exception as err:
        print(f"robocosim: warning: report.html not written: {err}", file=sys.stderr)
