"""`robocosim report DIR`: one self-contained page embedding every figure of the folder,
its tables and provenance, escaped, and readable in a real browser (headless Chromium)."""

import base64
import re
import shutil
import subprocess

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
    assert "results.csv" in page and "the first 200 of 601 rows" in page


def test_every_text_in_the_page_is_escaped(tmp_path):
    (tmp_path / "odd.csv").write_text('name,value\n"<script>alert(1)</script>",<b>x</b>\n')
    (tmp_path / "notes.md").write_text("# <img src=x onerror=alert(2)>\n")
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
    assert page.startswith("<!DOCTYPE html>") and "sweep: sweep" in page
    assert sorted(_embedded_images(page)) == sorted(p.read_bytes() for p in out.glob("*.png"))
    assert "max_stable_step.csv" in page and "runs.csv" in page
