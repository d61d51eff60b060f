"""The HTML report in a real headless browser (Debian's chromium): it loads without console
errors, its tables, charts and images are present and decoded, and a screenshot is taken.
A page with a deliberate JavaScript error must fail the same check (the harness can see
errors). Skips only when chromium is not installed; CI installs it (scripts/install-deps.sh).

Set RAYLAB_TEST_ARTIFACTS=DIR to keep the screenshot and the report.
"""

import os
import shutil
import subprocess

import pytest

from conftest import DATA, REPORTS

import headless  # noqa: E402

pytestmark = pytest.mark.skipif(headless.find_chromium() is None,
                                reason="chromium is not installed (apt-get install chromium)")

DOM_QUERY = """(() => {
  const imgs = [...document.images];
  return {
    tables: document.querySelectorAll('table.results').length,
    rows: document.querySelectorAll('table.results tbody tr').length,
    charts: document.querySelectorAll('img.chart').length,
    renders: document.querySelectorAll('img.render').length,
    heatmaps: document.querySelectorAll('img.heat').length,
    broken: imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt),
    header: document.querySelector('#run') ? document.querySelector('#run').innerText : '',
    captions: [...document.querySelectorAll('table.results caption')].map(c => c.innerText),
  };
})()"""


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("html")
    p = subprocess.run(["/usr/bin/python3", os.path.join(REPORTS, "report.py"),
                        os.path.join(DATA, "sweeps.json"), "-o", str(out), "--format", "html"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return out


def keep(path):
    dest = os.environ.get("RAYLAB_TEST_ARTIFACTS")
    if dest:
        os.makedirs(dest, exist_ok=True)
        shutil.copy(path, dest)


def test_report_loads_without_errors_and_has_everything(report_dir, tmp_path):
    html = report_dir / "report.html"
    page = headless.load_page(html.as_uri(), DOM_QUERY)
    assert page.errors == [], page.errors
    assert page.title == "raylab report: sweeps"
    dom = page.dom
    assert dom["tables"] == 4  # three sweeps and the failed points; no per-point Table 2
    assert dom["rows"] == 44
    assert dom["charts"] == 4
    assert dom["renders"] == 6  # cpu-omp, cuda-fixed, cuda-iterative, each beside the reference
    assert dom["heatmaps"] == 3
    assert dom["broken"] == []  # every inlined image decoded
    for text in ("NVIDIA H100 80GB HBM3", "7eab528c0ffe", "gpu-node-07"):
        assert text in dom["header"]
    assert any("against sphere count" in c for c in dom["captions"])
    shot = tmp_path / "report.png"
    shot.write_bytes(page.screenshot)
    assert page.screenshot[:8] == b"\x89PNG\r\n\x1a\n" and len(page.screenshot) > 50_000
    keep(shot)
    keep(html)


def test_a_page_with_a_javascript_error_is_caught(tmp_path):
    bad = tmp_path / "bad.html"
    bad.write_text("<!DOCTYPE html><html><head><title>bad</title></head><body>"
                   "<table class='results'><tr><td>1</td></tr></table>"
                   "<script>console.error('deliberate console error');"
                   "undefinedFunctionOnPurpose();</script></body></html>")
    page = headless.load_page(bad.as_uri(), DOM_QUERY)
    assert any("undefinedFunctionOnPurpose" in e for e in page.errors), page.errors
    assert any("deliberate console error" in e for e in page.errors), page.errors


def test_a_missing_image_is_caught(tmp_path):
    bad = tmp_path / "missing.html"
    bad.write_text("<!DOCTYPE html><html><body><img class='chart' alt='gone' "
                   "src='does-not-exist.png'></body></html>")
    page = headless.load_page(bad.as_uri(), DOM_QUERY)
    assert page.dom["broken"] == ["gone"]
    assert page.errors, "a failed resource load should be reported"


def test_dump_dom_has_tables_and_chart_images(report_dir):
    dom = headless.dump_dom((report_dir / "report.html").as_uri())
    assert dom.count('<table class="results"') == 4
    assert dom.count('<img class="chart"') == 4
    assert "data:image/png;base64," in dom
