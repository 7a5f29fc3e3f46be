"""`robocosim report DIR`: one self-contained page embedding every figure of the folder,
its tables and provenance, escaped, and readable in a real browser (headless Chromium)."""

import base64
import re
import shutil
import subprocess
from html.parser import HTMLParser

import numpy as np
import pytest
from conftest import SCENARIOS
from robocosim.orchestrator.cli.main import main

SIM2 = SCENARIOS / "sim2_task_space.toml"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _embedded_images(page: str) -> list[bytes]:
    return [base64.b64decode(b) for b in re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)",
                                                    page)]


def test_the_report_embeds_every_figure_of_a_run_folder(fmus, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(SIM2), "--stop-time", "0.06", "--output-dir", str(out)]) == 0
    case = out / "case"  # a subfolder, as reproduce writes one per case
    case.mkdir()
    shutil.copy(out / "task_error.png", case / "copy.png")
    assert main(["report", str(out)]) == 0
    page = (out / "report.html").read_text()
    figures = sorted(out.rglob("*.png"))
    assert len(figures) >= 6
    assert sorted(_embedded_images(page)) == sorted(p.read_bytes() for p in figures)
    assert "src='http" not in page and "src=\"http" not in page  # self-contained
    assert 'name = "sim2_task_space"' in page.replace("&quot;", '"')  # the scenario's text
    assert "metrics.json" in page and "max_task_error_mm" in page  # the provenance
    assert "results.csv" in page and "601 rows, 21 shown evenly spaced" in page  # no dump
    _check_structure(page)


class _Outline(HTMLParser):
    """The page's h2 ids in order, its tables' column counts, the summary's cells."""

    def __init__(self):
        super().__init__()
        self.h2, self.columns, self.summary, self._table, self._cell = [], [], [], [], None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "h2":
            self.h2.append(a.get("id"))
        elif tag == "table":
            self._table.append([a.get("id"), 0, 0])
        elif tag == "tr" and self._table:
            self._table[-1][2] = 0
        elif tag in ("td", "th") and self._table:
            self._table[-1][2] += 1
            self._table[-1][1] = max(self._table[-1][1], self._table[-1][2])
            self._cell = [] if self._table[-1][0] == "summary" else None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.summary.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "table" and self._table:
            self.columns.append(self._table.pop()[1])


def _check_structure(page: str) -> _Outline:
    """What ran, the summary with its verdict, Reading it, the figures, the details, in
    that order; every table at most MAX_TABLE_COLUMNS wide; numbers without float
    artefacts."""
    from robocosim.orchestrator.outputs.report import MAX_TABLE_COLUMNS

    outline = _Outline()
    outline.feed(page)
    order = [h for h in outline.h2 if h]
    assert order[:2] == ["what-ran", "summary-heading"] and order[-1] == "details", order
    assert order.index("reading") < order.index("figures") < order.index("details")
    assert outline.summary and max(outline.columns) <= MAX_TABLE_COLUMNS
    text = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", page)
    assert not re.search(r">[^<]*\d\.\d{9,}[^<]*</td>", text)  # 0.0006000000000000001
    return outline


def test_a_run_report_leads_with_its_verdict(fmus, tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(SIM2), "--step-size", "2e-4", "--stop-time", "0.1",
                 "--output-dir", str(out), "--no-margin"]) == 0
    assert main(["report", str(out)]) == 0
    page = (out / "report.html").read_text()
    assert "<h1>run: sim2_task_space</h1>" in page  # the scenario, not the folder's name
    cells = _check_structure(page).summary
    assert cells[cells.index("verdict") + 1] == "UNSTABLE"
    assert cells[cells.index("why") + 1].startswith("|i - i_d| after 50 ms")


def test_every_text_in_the_page_is_escaped(tmp_path):
    (tmp_path / "odd.csv").write_text('name,value\n"<script>alert(1)</script>",<b>x</b>\n')
    (tmp_path / "notes.md").write_text("# <img src=x onerror=alert(2)>\n")
    (tmp_path / "metrics.json").write_text('{"note": "<i>y</i>"}')  # a folder of results
    assert main(["report", str(tmp_path)]) == 0
    page = (tmp_path / "report.html").read_text()
    assert "<script>" not in page and "<b>x</b>" not in page and "<img src=x" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page and "&lt;b&gt;x&lt;/b&gt;" in page


def test_a_report_of_no_folder_is_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nosuch")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nosuch: not a folder" in err


def _solid_png(path, rgb, size=(160, 240)):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.imsave(path, np.broadcast_to(np.array(rgb, dtype=np.uint8), (*size, 3)).copy())


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium not on PATH (Debian: apt-get install "
                                             "chromium): the page is not opened in a browser")
def test_the_page_shows_its_figures_in_a_real_browser(tmp_path):
    _solid_png(tmp_path / "a_red.png", (230, 20, 20))
    _solid_png(tmp_path / "b_blue.png", (20, 20, 230))
    (tmp_path / "t.csv").write_text("a,b\n1,2\n")
    assert main(["report", str(tmp_path)]) == 0
    shot = tmp_path / "shot.png"
    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                    "--hide-scrollbars", "--window-size=1200,1600", f"--screenshot={shot}",
                    (tmp_path / "report.html").as_uri()],
                   check=True, capture_output=True, timeout=120)
    import matplotlib.image

    pixels = (matplotlib.image.imread(shot)[..., :3] * 255).round().astype(int)
    red = np.all(np.abs(pixels - [230, 20, 20]) <= 6, axis=-1).sum()
    blue = np.all(np.abs(pixels - [20, 20, 230]) <= 6, axis=-1).sum()
    # each figure is drawn whole (160 x 240 px): a broken image would draw neither colour
    assert red >= 0.95 * 160 * 240 and blue >= 0.95 * 160 * 240, (red, blue)
    rows, cols = np.nonzero(np.all(np.abs(pixels - [230, 20, 20]) <= 6, axis=-1))
    brows = np.nonzero(np.all(np.abs(pixels - [20, 20, 230]) <= 6, axis=-1))[0]
    assert rows.max() < brows.min()  # in the folder's order, one below the other


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium not on PATH (Debian: apt-get install "
                                             "chromium): the page is not opened in a browser")
def test_a_run_report_in_a_real_browser_shows_its_summary_and_fits_the_page(fmus, tmp_path):
    out = tmp_path / "run"
    assert main(["run", str(SIM2), "--stop-time", "0.1", "--output-dir", str(out),
                 "--no-margin"]) == 0
    assert main(["report", str(out)]) == 0
    uri = (out / "report.html").as_uri()
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
             "--window-size=1000,1400"]
    dom = subprocess.run([*flags, "--dump-dom", uri], check=True, capture_output=True,
                         text=True, timeout=120).stdout
    assert "id=\"summary\"" in dom and ">verdict<" in dom and ">stable<" in dom
    shot = tmp_path / "shot.png"
    subprocess.run([*flags, f"--screenshot={shot}", uri], check=True, capture_output=True,
                   timeout=120)
    import matplotlib.image

    pixels = matplotlib.image.imread(shot)[..., :3]
    assert pixels.shape[1] == 1000 and (pixels < 0.5).any()  # drawn, with text on it


def test_a_sweep_writes_its_report_with_its_figures(fmus, tmp_path, capsys):
    from robocosim.orchestrator.studies.runner import make_client

    client, local = make_client(workers=1)
    try:
        out = tmp_path / "sweep"
        assert main(["sweep", str(SIM2), "--step-sizes", "1e-4,2e-4", "--stop-time", "0.06",
                     "--no-bisect", "--scheduler", local.scheduler_address,
                     "--output-dir", str(out)]) == 0
    finally:
        client.close()
        local.close()
    page = (out / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and "<h1>sweep: sim2_task_space</h1>" in page
    cells = _check_structure(page).summary
    assert "jacobi/zoh" in cells and "limited by" in cells
    # the folder records the scenario as run: the report needs no --scenario
    assert 'name = "sim2_task_space"' in page.replace("&quot;", '"')
    assert "stop time</th><td class='text'>0.06" in page
    assert sorted(_embedded_images(page)) == sorted(p.read_bytes() for p in out.glob("*.png"))
    assert "max_stable_step.csv" in page and "runs.csv" in page


@pytest.mark.parametrize("content", [{}, {"notes.txt": "not a result"}])
def test_a_folder_without_results_gets_no_report(tmp_path, capsys, content):
    folder = tmp_path / "folder"
    folder.mkdir()
    for name, text in content.items():
        (folder / name).write_text(text)
    assert main(["report", str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"robocosim: error: {folder}: ")
    assert "an empty folder" in err if not content else "holds no results" in err
    assert not (folder / "report.html").exists()


@pytest.mark.parametrize("text", ['{"completed": tru', "[1, 2]"])
def test_a_malformed_metrics_json_is_said_malformed_not_missing(tmp_path, text):
    (tmp_path / "metrics.json").write_text(text)
    assert main(["report", str(tmp_path)]) == 0
    page = (tmp_path / "report.html").read_text()
    assert "metrics.json is not a JSON object (malformed or cut short)" in page
    assert "no metrics.json" not in page
