"""The HTML report in a real headless browser (Debian's chromium): in a 1280 x 800 window the
first screen shows the summary table and at least one chart (checked by the elements'
positions in the page, not by pixels), the page loads without JavaScript or console errors,
and every link and image resolves. A page with a deliberate JavaScript error, and one with a
missing image, must fail the same checks (the harness can see them). Skips only when chromium
is not installed; CI installs it (scripts/install-deps.sh).

Two reports: the hand-written sweeps fixture (GPU variants, three 1-D sweeps) and the runner's
own CPU output (a spheres x spp grid, kept images, the reference cache: the gallery, with FLIP
maps when flip-evaluator is in .venv). Set RAYLAB_TEST_ARTIFACTS=DIR to keep the screenshots
and the reports.
"""

import os
import shutil
import subprocess
from urllib.parse import unquote, urlparse

import pytest

from conftest import DATA, REPORTS, VENV_PYTHON

import headless  # noqa: E402

pytestmark = pytest.mark.skipif(headless.find_chromium() is None,
                                reason="chromium is not installed (apt-get install chromium)")

WIDTH, HEIGHT = 1280, 800

DOM_QUERY = """(() => {
  const box = el => { if (!el) return null; const r = el.getBoundingClientRect();
    return {top: r.top, bottom: r.bottom, left: r.left, right: r.right, width: r.width,
            height: r.height}; };
  const imgs = [...document.images];
  return {
    summary: box(document.querySelector('#summary table.summary')),
    summary_rows: document.querySelectorAll('#summary-1 table.summary tbody tr').length,
    key_charts: [...document.querySelectorAll('#summary-1 img.chart')].map(box),
    verdict: document.querySelector('#summary-1 p.verdict') ?
      document.querySelector('#summary-1 p.verdict').innerText : '',
    order: ['summary', 'anomalies', 'gallery', 'details'].map(id => {
      const el = document.getElementById(id); return el ? box(el).top : null; }),
    closed_details: [...document.querySelectorAll('details')].filter(d => !d.open).length,
    tables: document.querySelectorAll('table.results').length,
    charts: document.querySelectorAll('img.chart').length,
    renders: document.querySelectorAll('img.render').length,
    flips: document.querySelectorAll('img.flip').length,
    heatmaps: document.querySelectorAll('img.heat').length,
    broken: imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt),
    links: [...document.querySelectorAll('a[href]')].map(a => a.getAttribute('href')),
    ids: [...document.querySelectorAll('[id]')].map(e => e.id),
    header: document.querySelector('#run') ? document.querySelector('#run').textContent : '',
    scroll_width: document.documentElement.scrollWidth,
  };
})()"""


def make_report(tmp_path_factory, results, name):
    out = tmp_path_factory.mktemp(name)
    p = subprocess.run([VENV_PYTHON, os.path.join(REPORTS, "report.py"), results, "-o",
                        str(out), "--format", "html", "--against", "none"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return out


@pytest.fixture(scope="module")
def sweeps_report(tmp_path_factory):
    return make_report(tmp_path_factory, os.path.join(DATA, "sweeps.json"), "sweeps")


@pytest.fixture(scope="module")
def runner_report(tmp_path_factory):
    src = tmp_path_factory.mktemp("runner-data")
    shutil.copytree(os.path.join(DATA, "runner"), src / "runner")
    return make_report(tmp_path_factory, str(src / "runner" / "runner-cpu.json"), "runner")


def keep(path, name=None):
    dest = os.environ.get("RAYLAB_TEST_ARTIFACTS")
    if dest:
        os.makedirs(dest, exist_ok=True)
        shutil.copy(path, os.path.join(dest, name or os.path.basename(path)))


def load(report_dir):
    page = headless.load_page((report_dir / "report.html").as_uri(), DOM_QUERY, width=WIDTH,
                              height=HEIGHT)
    assert page.errors == [], page.errors
    return page


def check_first_screen(dom):
    s = dom["summary"]
    assert s is not None, "no summary table"
    assert 0 <= s["top"] < HEIGHT and s["bottom"] <= HEIGHT, f"summary table not on screen: {s}"
    assert s["right"] <= WIDTH, s
    assert dom["summary_rows"] >= 1
    charts = [c for c in dom["key_charts"] if c["top"] < HEIGHT - 150 and c["right"] <= WIDTH]
    assert charts, f"no chart on the first screen: {dom['key_charts']}"
    assert "Fastest:" in dom["verdict"]
    tops = dom["order"]
    assert tops[0] is not None and tops[1] is not None and tops[3] is not None
    assert [t for t in tops if t is not None] == sorted(t for t in tops if t is not None)
    assert dom["scroll_width"] <= WIDTH  # nothing pushes the page sideways


def check_links_and_images(dom, report_dir):
    assert dom["broken"] == []  # every image decoded, folded ones included
    ids = set(dom["ids"])
    assert len(ids) == len(dom["ids"]), "duplicate ids"
    for href in dom["links"]:
        if href.startswith("#"):
            assert href[1:] in ids, href
            continue
        u = urlparse(href)
        assert not u.scheme and not u.netloc, href  # nothing from the network
        assert (report_dir / unquote(u.path)).is_file(), href


def test_first_screen_answers_which_variant_how_fast(sweeps_report, tmp_path):
    page = load(sweeps_report)
    assert page.title == "raylab report: sweeps"
    dom = page.dom
    check_first_screen(dom)
    assert "cuda-iterative" in dom["verdict"] and "faster than cpu-omp" in dom["verdict"]
    check_links_and_images(dom, sweeps_report)
    assert dom["tables"] == 4  # three sweeps and the failed points, folded; no Table 2
    assert dom["charts"] == 4  # every chart once: key charts first, the rest in the details
    assert dom["renders"] == 4 and dom["heatmaps"] == 3  # the reference, 3 variants against it
    assert dom["closed_details"] >= 3
    for text in ("NVIDIA H100 80GB HBM3", "7eab528c0ffe", "gpu-node-07"):
        assert text in dom["header"]
    shot = tmp_path / "sweeps.png"
    shot.write_bytes(page.screenshot)
    assert page.screenshot[:8] == b"\x89PNG\r\n\x1a\n" and len(page.screenshot) > 50_000
    keep(shot)
    keep(sweeps_report / "report.html", "sweeps-report.html")


def test_runner_report_first_screen_and_gallery(runner_report, tmp_path):
    page = load(runner_report)
    dom = page.dom
    check_first_screen(dom)
    assert dom["summary_rows"] == 4  # spheres {10, 40} x spp {1, 2}: one table
    check_links_and_images(dom, runner_report)
    assert dom["renders"] == 8 + 4  # every record, and each point's reference
    assert dom["heatmaps"] == 8
    from flip_errors import flip_module
    assert dom["flips"] == (8 if flip_module() is not None and VENV_PYTHON.endswith(
        ".venv/bin/python3") else 0)
    assert (runner_report / "images").is_dir()
    shot = tmp_path / "runner.png"
    shot.write_bytes(page.screenshot)
    keep(shot)
    keep(runner_report / "report.html", "runner-report.html")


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


def test_a_summary_below_the_first_screen_is_caught(tmp_path):
    page_file = tmp_path / "late.html"
    page_file.write_text("<!DOCTYPE html><html><body><div style='height:1500px'></div>"
                         "<section id='summary'><div id='summary-1'><p class='verdict'>"
                         "Fastest: x</p><table class='summary'><tbody><tr><td>1</td></tr>"
                         "</tbody></table></div></section><section id='anomalies'></section>"
                         "<section id='details'></section></body></html>")
    dom = headless.load_page(page_file.as_uri(), DOM_QUERY, width=WIDTH, height=HEIGHT).dom
    with pytest.raises(AssertionError, match="summary table not on screen"):
        check_first_screen(dom)
