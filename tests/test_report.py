"""The registration report (`azacc.report`, `azacc estimate --report`): its numbers are the
estimate's, it is one self-contained page, and a real headless browser renders it with every
figure loaded."""

import base64
import dataclasses
import os
import re
import shutil
import subprocess

import jax
import numpy as np
import pytest

import azacc
from azacc import cli
from azacc._engine.biases import to_display
from azacc.report import registration_report

KINDS = ("azimuth", "range", "time")


@pytest.fixture(scope="module")
def fitted():
    scene = azacc.scenarios.novosibirsk()
    rng = np.random.default_rng(4)
    tracks = [
        azacc.Track.straight(rng.uniform([0.0, 0.0], [250.0, 380.0]), rng.uniform(-0.2, 0.2, 2), 300.0)
        for _ in range(10)
    ]
    truth = {"azimuth": np.radians([0.05, -0.02, 0.03, 0.0]), "range": np.array([0.05, 0.0, -0.03, 0.02]),
             "time": np.array([0.2, 0.1, 0.3, 0.0])}  # fmt: skip
    plots, _ = azacc.simulate(jax.random.key(0), scene, tracks, truth, outlier_probability=0.002)
    reports = azacc.simulate_reports(jax.random.key(1), tracks, sigma=0.02)
    plots = dataclasses.replace(plots, reference=reports)
    return scene, plots, azacc.estimate_biases(plots, scene, biases=KINDS)


@pytest.fixture(scope="module")
def page(fitted):
    scene, plots, est = fitted
    return registration_report(est, plots, scene, source="simulated")


def test_the_report_holds_the_estimates_numbers(fitted, page):
    _, _, est = fitted
    for k, name in enumerate(est.names):
        row = re.search(rf"<tr><td>{name}</td>.*?</tr>", page).group(0)
        cells = re.findall(r"<td>([+-]\d+(?:\.(\d+))?) ± (\d+(?:\.\d+)?)</td>", row)
        assert len(cells) == len(KINDS)
        for kind, (shown, decimals, sigma) in zip(KINDS, cells):
            # each bias ± σ in the display unit: σ to two significant digits, the value to its place
            value, std = to_display(kind, est.value(kind)[k]), to_display(kind, est.std_of(kind)[k])
            place = 10.0 ** -len(decimals)
            assert sigma.count(".") == (len(decimals) > 0) and len(sigma.partition(".")[2]) == len(decimals)
            assert abs(float(sigma) - std) <= place / 2 * (1 + 1e-9)
            assert 10 <= float(sigma) / place < 100  # two significant digits
            assert abs(float(shown) - value) <= place / 2 * (1 + 1e-9)
        assert f"{int(est.plots_used[k]):,}" in row
    assert f"χ²/dof = {est.chi2 / est.dof:.3f}" in page
    assert f"{est.reference.used:,} of {est.reference.reports:,} reports fitted" in page
    assert "Azimuth bias against time offset of the same radar" in page
    # Self-contained: every figure is an embedded PNG that decodes, nothing is fetched.
    images = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    assert len(images) == 3
    for data in images:
        assert base64.b64decode(data)[:8] == b"\x89PNG\r\n\x1a\n"
    assert not re.search(r'(src|href)="(https?:|//)', page)


def test_what_was_not_identified_is_said(fitted):
    scene, _, est = fitted
    q = 2 * len(est.names)  # the estimate cut to its first two kinds, without the reference
    cut = dataclasses.replace(est, kinds=KINDS[:2], biases=est.biases[:q], covariance=est.covariance[:q, :q],
                              std=est.std[:q], reference=None)  # fmt: skip
    page = registration_report(cut, None, scene)  # an archive's report: tables and correlations only
    assert "residuals and tracks are not kept" in page and page.count("data:image/png") == 1
    assert "Not estimated (not asked for): gain, time" in page
    assert "Time offsets: without a reference sensor" in page
    assert "No reference sensor" in page


@pytest.mark.slow
def test_estimate_writes_the_report_beside_the_corrections(tmp_path, capsys):
    csv = tmp_path / "plots.csv"
    assert cli.main(["simulate", "--out", str(csv), "--aircraft", "4", "--duration", "200"]) == 0
    report, corrections = tmp_path / "r.html", tmp_path / "c.json"
    assert cli.main(["estimate", str(csv), "--report", str(report), "--corrections", str(corrections)]) == 0
    page = report.read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and "Biases per radar" in page and corrections.exists()
    capsys.readouterr()
    assert cli.main(["estimate", str(csv), "--report", str(tmp_path / "r.pdf")]) == 2
    assert "--report must name an .html file" in capsys.readouterr().err


def _browser():
    found = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if found is None:
        if os.environ.get("AZACC_REQUIRE_BROWSER"):
            pytest.fail("AZACC_REQUIRE_BROWSER is set, and no chromium is installed")
        pytest.skip("no headless browser (apt-get install chromium; CI installs it)")
    return found


def test_a_headless_browser_renders_the_report_with_every_figure(page, tmp_path):
    browser = _browser()
    text, page = page, tmp_path / "report.html"
    page.write_text(text, encoding="utf-8")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--allow-file-access-from-files"]
    dom = subprocess.run([browser, *flags, "--dump-dom", page.as_uri()], capture_output=True, text=True,
                         timeout=120, check=True).stdout  # fmt: skip
    # The page's own script counts the images that decoded (naturalWidth > 0) once it has loaded.
    assert 'data-figures="3 of 3 loaded"' in dom
    shot = tmp_path / "report.png"
    subprocess.run([browser, *flags, f"--screenshot={shot}", "--window-size=1200,2400", page.as_uri()],
                   capture_output=True, timeout=120, check=True)  # fmt: skip
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 50_000
