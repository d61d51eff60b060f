"""The source report (reports/source_report.py): annotated source pages, the per-line charts,
the diff page, the command line, and its part of `raylab report`.

The fixtures are data/source/profile-fixture.json and diff-fixture.json (make_source_fixtures.py
writes them). Every expected number here is read from those files, not written into the tests,
so a profile recorded on a GPU can replace profile-fixture.json; test_fixture_covers_the_cases
says what such a replacement must still contain.
"""

import base64
import contextlib
import copy
import io
import json
import os
import re
import subprocess
import xml.etree.ElementTree as ET
from html.parser import HTMLParser

import pytest

from conftest import DATA, REPORTS

import raylab_results  # noqa: E402
import report  # noqa: E402
import source_profile  # noqa: E402
import source_report  # noqa: E402
import units  # noqa: E402

SOURCE = os.path.join(DATA, "source")
PROFILE = os.path.join(SOURCE, "profile-fixture.json")
DIFF = os.path.join(SOURCE, "diff-fixture.json")
TOP = 5  # the CLI run's --top: below the fixture's number of lines, so the cut shows
PYTHON = "/usr/bin/python3"
VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source",
        "track", "wbr"}


def raw_profile():
    with open(PROFILE, encoding="utf-8") as f:
        return json.load(f)


def attributed(kernel):
    return [ln for ln in kernel["lines"] if ln["pcs"] > 0]


# ---------------------------------------------------------------------------------------------
# A small DOM from html.parser, failing on unbalanced or misnested tags

class Node:
    def __init__(self, tag, attrs, parent=None):
        self.tag, self.attrs, self.parent = tag, dict(attrs), parent
        self.children, self.parts = [], []

    @property
    def classes(self):
        return (self.attrs.get("class") or "").split()

    def text(self):
        return "".join(p if isinstance(p, str) else p.text() for p in self.parts)

    def find_all(self, tag=None, cls=None):
        out = []
        for c in self.children:
            if (tag is None or c.tag == tag) and (cls is None or cls in c.classes):
                out.append(c)
            out += c.find_all(tag, cls)
        return out


class StrictParser(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.root = Node("#document", [])
        self.cur = self.root
        self.doctype = None
        self.errors = []

    def handle_decl(self, decl):
        self.doctype = decl

    def handle_starttag(self, tag, attrs):
        node = Node(tag, attrs, self.cur)
        self.cur.children.append(node)
        self.cur.parts.append(node)
        if tag not in VOID:
            self.cur = node

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        if tag not in VOID:
            self.cur = self.cur.parent

    def handle_endtag(self, tag):
        if tag in VOID:
            return
        if self.cur.tag != tag:
            self.errors.append(f"</{tag}> closes <{self.cur.tag}>")
            return
        self.cur = self.cur.parent

    def handle_data(self, data):
        self.cur.parts.append(data)


def parse_html(path):
    with open(path, encoding="utf-8") as f:
        text = f.read()
    p = StrictParser()
    p.feed(text)
    p.close()
    assert p.errors == [], p.errors[:5]
    assert p.cur is p.root, f"<{p.cur.tag}> never closed"
    assert p.doctype and p.doctype.lower() == "doctype html"
    ids = [n.attrs["id"] for n in p.root.find_all() if "id" in n.attrs]
    assert len(ids) == len(set(ids)), "duplicate ids"
    return p.root, text


def rgb(colour):
    m = re.fullmatch(r"#([0-9a-f]{2})([0-9a-f]{2})([0-9a-f]{2})", colour)
    assert m, colour
    return tuple(int(g, 16) for g in m.groups())


def background(node):
    m = re.search(r"background:\s*(#[0-9a-f]{6})", node.attrs.get("style", ""))
    return m.group(1) if m else None


def attr_number(node, name):
    v = node.attrs.get(name)
    return None if v in (None, "") else float(v)


def svg_ids(path):
    return [el.get("id") for el in ET.parse(path).iter() if el.get("id")]


# ---------------------------------------------------------------------------------------------
# Fixtures: one run of the command line (in-process: matplotlib is imported once), one report

@pytest.fixture(scope="module")
def cli(tmp_path_factory):
    out = tmp_path_factory.mktemp("source")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = source_report.run([PROFILE, "--diff", DIFF, "-o", str(out), "--top", str(TOP)])
    assert rc == 0
    return out, buf.getvalue()


def kernel_files(out, doc):
    slugs = source_report.kernel_slugs(source_profile.parse_profile(doc).kernels)
    return [(k, slug, out / f"{slug}.source.html") for k, slug in zip(doc["kernels"], slugs)]


# ---------------------------------------------------------------------------------------------
# The fixture and the schema

def test_fixture_covers_the_cases():
    doc = raw_profile()
    assert doc["schema"] == "raylab-source-profile" and doc["schema_version"] == 1
    kernels = doc["kernels"]
    assert len(kernels) >= 2, "the tests want two kernels"
    assert any(len({ln["file"] for ln in k["lines"]}) >= 2 for k in kernels)
    reasons = {r for k in kernels for ln in k["lines"] for r in ln["stalls"]}
    assert len(reasons) >= 3, "several stall reasons"
    assert any(ln["samples"] == 0 and ln["pcs"] > 0 for k in kernels for ln in k["lines"]), \
        "a line with instructions and no sample"
    assert any(k["unattributed"]["pcs"] > 0 for k in kernels), "an unattributed bucket"
    assert any(ln["derived"]["divergent_branch_targets"] for k in kernels for ln in k["lines"])


def test_fixture_follows_the_schema_formulas():
    """The derived figures and shares are what docs/results-schema.md says they are (this also
    checks a recorded profile that replaces the fixture)."""
    inst, div, uni = "smsp__sass_inst_executed", "smsp__sass_branch_targets_threads_divergent", \
        "smsp__sass_branch_targets_threads_uniform"

    def ratio(a, b):
        return None if a is None or not b else a / b

    for k in raw_profile()["kernels"]:
        keys = [(ln["file"], ln["line"]) for ln in k["lines"]]
        assert keys == sorted(keys) and len(set(keys)) == len(keys)
        for ln in k["lines"]:
            c, d = ln["counters"], ln["derived"]
            expect = {"inst_share": ratio(c.get(inst), k["totals"].get(inst)),
                      "threads_per_inst": ratio(c.get("smsp__sass_thread_inst_executed"),
                                                c.get(inst)),
                      "divergent_share": ratio(c.get(div), (c.get(div) or 0) + (c.get(uni) or 0))}
            for key, v in expect.items():
                assert d[key] == (None if v is None else pytest.approx(v)), (ln["line"], key)
            assert d["divergent_branch_targets"] == c.get(div)
            assert ln["sample_share"] == (pytest.approx(ln["samples"] / k["totals"]["samples"])
                                          if k["totals"]["samples"] else None)
            assert sum(ln["stalls"].values()) == ln["samples"]
            assert all(n > 0 for n in ln["stalls"].values())  # reasons with no sample left out


def test_loader_reads_the_fixture_in_file_order():
    prof = source_profile.load_profile(PROFILE)
    doc = raw_profile()
    assert [k.name for k in prof.kernels] == [k["name"] for k in doc["kernels"]]
    for k, raw in zip(prof.kernels, doc["kernels"]):
        assert [(ln.file, ln.line) for ln in k.lines] == [(ln["file"], ln["line"])
                                                          for ln in raw["lines"]]


# ---------------------------------------------------------------------------------------------
# The annotated source page

def test_pages_are_valid_self_contained_html(cli):
    out, _ = cli
    for _, _, page in kernel_files(out, raw_profile()):
        root, text = parse_html(page)
        assert root.find_all("title") and root.find_all("meta")
        assert "<script" not in text and "<link" not in text
        for n in root.find_all():
            for a in ("src", "href"):
                assert a not in n.attrs, f"{n.tag} {a}={n.attrs[a]}: the page must stand alone"


def test_one_row_per_attributed_line_with_its_numbers(cli):
    out, _ = cli
    for kernel, _, page in kernel_files(out, raw_profile()):
        root, _ = parse_html(page)
        rows = root.find_all("tr", "line")
        lines = attributed(kernel)
        assert [(r.attrs["data-file"], int(r.attrs["data-line"])) for r in rows] == \
            [(ln["file"], ln["line"]) for ln in lines]
        for row, ln in zip(rows, lines):
            d = ln["derived"]
            cells = {next(k for k in c.classes if k not in ("num", "text", "missing")): c.text()
                     for c in row.find_all("td")}
            assert cells["ln"] == str(ln["line"])
            assert cells["code"] == (ln["code"] if ln["code"] is not None
                                     else "(code not recorded)")
            assert attr_number(row, "data-samples") == ln["samples"]
            assert cells["samples"] == units.count(ln["samples"])
            for attr, key, cell in (("data-sample-share", None, "sample-share"),
                                    ("data-inst-share", "inst_share", "inst-share"),
                                    ("data-divergent-share", "divergent_share",
                                     "divergent-share")):
                v = ln["sample_share"] if key is None else d[key]
                assert attr_number(row, attr) == v
                assert cells[cell] == (units.MISSING if v is None else units.percent(v * 100))
            assert attr_number(row, "data-threads-per-inst") == d["threads_per_inst"]
            assert cells["threads"] == (units.MISSING if d["threads_per_inst"] is None
                                        else units.sig(d["threads_per_inst"]))
            assert cells["divergent"] == (units.MISSING if d["divergent_branch_targets"] is None
                                          else units.count(d["divergent_branch_targets"]))
            spr, ideal = d["sectors_per_request"], d["ideal_sectors_per_request"]
            assert cells["sectors"] == (units.MISSING if spr is None else
                                        f"{units.sig(spr)} ({units.MISSING if ideal is None else units.sig(ideal)})")
            # The stall bar: one segment per reason of the line, with its samples.
            segs = row.find_all("span", None)
            got = {s.attrs["data-reason"]: float(s.attrs["data-samples"]) for s in segs
                   if "data-reason" in s.attrs}
            assert got == {r: float(n) for r, n in ln["stalls"].items()}


def test_row_colour_rises_with_sample_share(cli):
    out, _ = cli
    for kernel, _, page in kernel_files(out, raw_profile()):
        root, _ = parse_html(page)
        rows = root.find_all("tr", "line")
        pairs = [(attr_number(r, "data-sample-share") or 0.0, rgb(background(r))) for r in rows]
        pairs.sort()
        # One hue: every colour is white mixed with the hottest line's, up to rounding.
        full = pairs[-1][1]
        axis = max(range(3), key=lambda i: 255 - full[i])
        for share, colour in pairs:
            t = (255 - colour[axis]) / max(255 - full[axis], 1)
            for i in range(3):
                assert abs(colour[i] - (255 + (full[i] - 255) * t)) <= 1.01, (share, colour)
        for (s1, c1), (s2, c2) in zip(pairs, pairs[1:]):
            assert sum(c2) <= sum(c1), f"share {s2} is lighter than {s1}"
        assert pairs[0][1] == (255, 255, 255) or pairs[0][0] > 0
        if any(s == 0 for s, _ in pairs):
            assert all(c == (255, 255, 255) for s, c in pairs if s == 0)
        top = max(pairs)
        assert sum(top[1]) < sum(pairs[0][1]) or top[0] == pairs[0][0]
        # The legend's swatches run from white to the hottest line's colour.
        legend = root.find_all("ul", "share-legend")[0].find_all("li")
        swatches = [rgb(background(li.find_all("span")[0])) for li in legend]
        assert swatches[0] == (255, 255, 255) and swatches[-1] == top[1]
        assert float(legend[-1].attrs["data-share"]) == pytest.approx(top[0])


def test_stall_legend_covers_every_reason_with_one_colour_each(cli):
    out, _ = cli
    for kernel, _, page in kernel_files(out, raw_profile()):
        root, _ = parse_html(page)
        legend = {li.attrs["data-reason"]: background(li.find_all("span")[0])
                  for li in root.find_all("ul", "stall-legend")[0].find_all("li")}
        present = {r for ln in kernel["lines"] for r, n in ln["stalls"].items() if n > 0} | \
            {r for r, n in kernel["stalls"].items() if n > 0}
        assert set(legend) == present
        assert len(set(legend.values())) == len(legend), "two reasons share a colour"
        for seg in (s for s in root.find_all("span") if "data-reason" in s.attrs):
            assert background(seg) == legend[seg.attrs["data-reason"]]


def test_header_names_the_run(cli):
    out, _ = cli
    doc = raw_profile()
    for kernel, _, page in kernel_files(out, doc):
        root, text = parse_html(page)
        header = {tr.find_all("th")[0].text(): tr.find_all("td")[0].text()
                  for tr in root.find_all("table", "header")[0].find_all("tr")}
        assert header["Kernel"] == kernel["name"]
        assert header["Variant"].startswith(doc["variant"])
        assert header["Scene"].startswith(doc["scene"])
        assert header["GPU"] == doc["gpu"]
        assert units.count(doc["sampling"]["period_cycles"]) in header["PC sampling"]
        assert f"{units.count(doc['sampling']['samples'])} samples" in header["Samples"]
        assert f"{units.count(doc['sampling']['dropped'])} dropped" in header["Samples"]
        assert header["Check"].startswith(doc["check"]["status"])
        assert f"{units.count(kernel['unattributed']['pcs'])} PCs" in header["Unattributed"]
        assert header["This kernel"].startswith(f"{units.count(kernel['totals']['samples'])} "
                                                "samples")


def test_context_rows_lie_between_attributed_lines_of_their_file(cli):
    out, _ = cli
    for kernel, _, page in kernel_files(out, raw_profile()):
        root, _ = parse_html(page)
        for body in root.find_all("tbody"):
            file = body.attrs["data-file"]
            mine = [ln["line"] for ln in attributed(kernel) if ln["file"] == file]
            for row in body.find_all("tr", "context"):
                n = int(row.attrs["data-line"])
                assert row.attrs["data-file"] == file
                assert min(mine) < n < max(mine) and n not in mine


def write_tree(tmp_path, n_lines):
    src = tmp_path / "tree" / "src"
    src.mkdir(parents=True)
    text = [f"int line_{i} = {i};  // <{i}> & more" for i in range(1, n_lines + 1)]
    (src / "k.cu").write_text("\n".join(text) + "\n")
    return str(tmp_path / "tree"), text


def one_file_profile(text, numbers):
    doc = raw_profile()
    k = doc["kernels"][0]
    template = attributed(k)[0]
    k["lines"] = []
    for n in numbers:
        ln = copy.deepcopy(template)
        ln.update(file="src/k.cu", line=n, code=text[n - 1])
        k["lines"].append(ln)
    doc["kernels"] = [k]
    doc["source_root"] = "/nowhere/at/all"
    return doc


def page_for(doc, tmp_path, roots):
    prof = source_profile.parse_profile(doc)
    sources = source_report.SourceFiles(roots)
    path = tmp_path / "page.html"
    path.write_text(source_report.kernel_page(prof, prof.kernels[0], sources), encoding="utf-8")
    return parse_html(str(path))


def test_context_from_the_source_tree_and_long_runs_cut(tmp_path):
    root_dir, text = write_tree(tmp_path, 60)
    numbers = [5, 7, 10, 40]
    root, _ = page_for(one_file_profile(text, numbers), tmp_path, [root_dir])
    context = [int(r.attrs["data-line"]) for r in root.find_all("tr", "context")]
    edge, run = source_report.CONTEXT_EDGE, list(range(11, 40))
    assert len(run) > source_report.MAX_CONTEXT_RUN
    assert context == [6, 8, 9] + run[:edge] + run[-edge:]  # nothing before 5 or after 40
    gaps = root.find_all("tr", "gap")
    assert len(gaps) == 1 and gaps[0].text().startswith(f"\u22ee{len(run) - 2 * edge} lines")
    for r in root.find_all("tr", "context"):  # the file's text, escaped and read back
        assert r.find_all("td", "code")[0].text() == text[int(r.attrs["data-line"]) - 1]


def test_no_context_from_a_file_that_differs(tmp_path):
    root_dir, text = write_tree(tmp_path, 20)
    doc = one_file_profile(text, [3, 9])
    doc["kernels"][0]["lines"][1]["code"] = "something else"
    root, page_text = page_for(doc, tmp_path, [root_dir])
    assert root.find_all("tr", "context") == []
    assert len(root.find_all("tr", "line")) == 2
    assert "differs from the profiled one" in page_text


def test_code_is_escaped(tmp_path):
    doc = raw_profile()
    ln = attributed(doc["kernels"][0])[0]
    ln["code"] = '  if (a < b && c > d) s = "<script>alert(1)</script>";'
    root, text = page_for(doc, tmp_path, [])
    assert "<script" not in text
    row = root.find_all("tr", "line")[0]
    assert row.find_all("td", "code")[0].text() == ln["code"]


def test_a_profile_without_samples(tmp_path):
    """Sampling unavailable (another profiler holds the device): SASS counters only. The rows
    are white, the page and the hot-spot chart say why there is nothing to show."""
    import source_charts

    doc = raw_profile()
    doc["sampling"] = {"status": "unavailable", "reason": "sampling not supported"}
    k = doc["kernels"][1]
    k["totals"]["samples"], k["stalls"], k["unattributed"]["samples"] = 0, {}, 0
    for ln in k["lines"]:
        ln.update(samples=0, sample_share=None, stalls={})
    prof = source_profile.parse_profile(doc)
    kernel = prof.kernels[1]
    path = tmp_path / "k.html"
    path.write_text(source_report.kernel_page(prof, kernel, source_report.SourceFiles([])))
    root, text = parse_html(str(path))
    rows = root.find_all("tr", "line")
    assert len(rows) == len(attributed(k))
    assert all(background(r) == "#ffffff" for r in rows)
    assert root.find_all("ul", "stall-legend") == [] and "not coloured" in text
    assert "unavailable" in text and "sampling not supported" in text
    chart = source_charts.hotspots_chart(prof, kernel, str(tmp_path), "hot", TOP)
    assert chart["bars"] == []
    assert not [i for i in svg_ids(chart["files"][1]) if i.startswith("hotspot-")]
    assert "sampling not supported" in "".join(ET.parse(chart["files"][1]).getroot().itertext())


# ---------------------------------------------------------------------------------------------
# Charts

def test_charts_are_png_and_svg_with_one_bar_per_top_line(cli):
    out, _ = cli
    prof = source_profile.load_profile(PROFILE)
    for kernel, slug in zip(prof.kernels, source_report.kernel_slugs(prof.kernels)):
        for kind, key, prefix in (("divergence", "divergent_branch_targets", "divergence-bar-"),
                                  ("hotspots", "samples", "hotspot-")):
            png, svg = out / f"{slug}.{kind}.png", out / f"{slug}.{kind}.svg"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
            ids = [i for i in svg_ids(svg) if i.startswith(prefix)]
            ranks = {int(i[len(prefix):].split("-")[0]) for i in ids}
            nonzero = sum(1 for ln in kernel.lines if ln.value(key) > 0)
            assert len(ranks) == min(TOP, nonzero), (slug, kind)
            assert ranks == set(range(len(ranks)))


def test_top_n_ordering(cli):
    out, _ = cli
    with open(out / "charts.json", encoding="utf-8") as f:
        manifest = json.load(f)
    doc = raw_profile()
    by_kind = {}
    for c in manifest:
        by_kind.setdefault(c["kind"], []).append(c)
    for kind, value in (("source-divergence", lambda ln: ln["derived"]["divergent_branch_targets"]
                         or 0), ("source-hotspots", lambda ln: ln["samples"])):
        for kernel, chart in zip(doc["kernels"], by_kind[kind]):
            ranked = sorted((ln for ln in kernel["lines"] if value(ln) > 0),
                            key=lambda ln: (-value(ln), ln["file"], ln["line"]))[:TOP]
            assert [(b["file"], b["line"]) for b in chart["bars"]] == \
                [(ln["file"], ln["line"]) for ln in ranked]
            assert [b["value"] for b in chart["bars"]] == [value(ln) for ln in ranked]
            if kind == "source-hotspots":
                for b, ln in zip(chart["bars"], ranked):
                    assert b["segments"] == ln["stalls"]


def test_chart_bars_are_labelled_file_line_and_code(cli):
    out, _ = cli
    with open(out / "charts.json", encoding="utf-8") as f:
        manifest = json.load(f)
    for c in manifest:
        svg = next(p for p in c["files"] if p.endswith(".svg"))
        text = "".join(ET.parse(svg).getroot().itertext())
        for b in c["bars"]:
            assert re.match(r".*:\d+  ", b["label"]) and f":{b['line']}  " in b["label"]
            assert b["label"] in text  # text kept as text in the SVG


def test_stall_colours_are_the_pages_colours(cli):
    import source_colors

    assert len(set(source_colors.STALL_COLORS.values())) == len(source_colors.STALL_COLORS)
    assert source_colors.stall_color("a_reason_from_a_future_gpu") == \
        source_colors.stall_color("a_reason_from_a_future_gpu")
    out, _ = cli
    with open(out / "charts.json", encoding="utf-8") as f:
        hot = [c for c in json.load(f) if c["kind"] == "source-hotspots"]
    for c in hot:
        svg = ET.parse(next(p for p in c["files"] if p.endswith(".svg")))
        for el in svg.iter():
            gid = el.get("id") or ""
            if gid.startswith("hotspot-"):
                reason = gid.split("-", 2)[2]
                style = " ".join(p.get("style", "") for p in el.iter())
                assert source_colors.stall_color(reason) in style, gid


# ---------------------------------------------------------------------------------------------
# The diff page

def test_diff_page_ranks_lines_by_score_with_both_sides(cli):
    out, _ = cli
    with open(DIFF, encoding="utf-8") as f:
        diff = json.load(f)
    root, _ = parse_html(out / "diff.html")
    rows = root.find_all("tr", "diff-line")
    assert len(rows) == len(diff["lines"])
    scores = [float(r.attrs["data-score"]) for r in rows]
    assert scores == sorted(scores, reverse=True)
    by_key = {(ln["file"], ln["line"]): ln for ln in diff["lines"]}
    for rank, row in enumerate(rows, start=1):
        ln = by_key[(row.attrs["data-file"], int(row.attrs["data-line"]))]
        cells = [c.text() for c in row.find_all("td")]
        assert cells[0] == str(rank) and float(row.attrs["data-score"]) == ln["score"]
        for i, key in ((4, "inst_executed"), (6, "divergent_branch_targets"), (8, "samples")):
            for side, col in (("a", i), ("b", i + 1)):
                expect = units.MISSING if ln[side] is None else units.count(ln[side][key])
                assert cells[col] == expect, (rank, side, key)
        only = "only-a" if ln["b"] is None else "only-b" if ln["a"] is None else "both"
        assert only in row.classes
    assert any("only-a" in r.classes for r in rows) or all(ln["b"] for ln in diff["lines"])


# ---------------------------------------------------------------------------------------------
# Command line

def test_cli_prints_the_files_it_wrote(cli):
    out, stdout = cli
    listed = [line.strip() for line in stdout.splitlines()[1:]]
    assert listed and all((out / p).is_file() for p in listed)
    on_disk = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert sorted(listed) == on_disk
    assert {"index.html", "diff.html", "charts.json"} <= set(listed)
    root, _ = parse_html(out / "index.html")
    for a in root.find_all("a"):  # the index's links resolve
        assert (out / a.attrs["href"]).is_file(), a.attrs["href"]


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.update(schema="raylab-results"), "schema"),
    (lambda d: d.update(schema_version=2), "schema_version"),
    (lambda d: d.pop("kernels"), "kernels"),
    (lambda d: d["kernels"][1].pop("name"), "kernels[1].name"),
    (lambda d: d["kernels"][0]["lines"][2].update(line="42"), "kernels[0].lines[2].line"),
    (lambda d: d["kernels"][0]["lines"][1]["derived"].update(inst_share="high"),
     "kernels[0].lines[1].derived.inst_share"),
    (lambda d: d["kernels"][1]["lines"][0]["stalls"].update(wait=None),
     "kernels[1].lines[0].stalls.wait"),
    (lambda d: d["kernels"][0]["lines"][0].pop("counters"), "kernels[0].lines[0].counters"),
    (lambda d: d["kernels"][0]["lines"].append(dict(d["kernels"][0]["lines"][0])),
     "kernels[0].lines["),
    (lambda d: d["sampling"].update(period_cycles="often"), "sampling.period_cycles"),
    (lambda d: d["kernels"][0].pop("unattributed"), "kernels[0].unattributed"),
])
def test_malformed_profile_exits_2_naming_file_and_field(tmp_path, capsys, mutate, field):
    doc = raw_profile()
    mutate(doc)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    assert source_report.run([str(path), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(path) in err and field in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.update(schema="raylab-source-profile"), "schema"),
    (lambda d: d["lines"][3].update(score=None), "lines[3].score"),
    (lambda d: d["lines"][0].update(a=None, b=None), "lines[0]"),
    (lambda d: d["lines"][1]["a"].update(samples="x"), "lines[1].a.samples"),
])
def test_malformed_diff_exits_2_naming_file_and_field(tmp_path, capsys, mutate, field):
    with open(DIFF, encoding="utf-8") as f:
        doc = json.load(f)
    mutate(doc)
    path = tmp_path / "bad-diff.json"
    path.write_text(json.dumps(doc))
    assert source_report.run([PROFILE, "--diff", str(path), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and field in err, err


def test_the_script_exits_2_on_bad_input(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": "raylab-source-profile", "schema_version": 1, "kernels": [')
    p = subprocess.run([PYTHON, os.path.join(REPORTS, "source_report.py"), str(bad), "-o",
                        str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and str(bad) in p.stderr and "not valid JSON" in p.stderr
    p = subprocess.run([PYTHON, os.path.join(REPORTS, "source_report.py"), PROFILE, "-o",
                        str(tmp_path / "o"), "--top", "0"], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2 and "--top" in p.stderr


# ---------------------------------------------------------------------------------------------
# raylab report: records with source_profile

@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    """A results file of three records: one with a profile (the fixture's smallest kernel, to
    keep the charts quick), one whose profile is missing, one the runner gave none (a CPU
    variant, with the runner's reason)."""
    tmp = tmp_path_factory.mktemp("report")
    with open(os.path.join(DATA, "table2.json"), encoding="utf-8") as f:
        doc = json.load(f)
    recs = [r for r in doc["records"] if r["params"]["variant"] in
            ("cpu-omp", "cuda-fixed", "cuda-shared")]
    for r in recs:
        r.pop("metrics", None)  # no metric chart: this test is about the source part
    prof = raw_profile()
    prof["kernels"] = [min(prof["kernels"], key=lambda k: len(k["lines"]))]
    (tmp / "run.source").mkdir()
    (tmp / "run.source" / "point-fixed.json").write_text(json.dumps(prof))
    recs[0].update(source_profile=None,
                   source_profile_error="CPU variant: source-level profiling reads CUDA kernels")
    recs[1]["source_profile"] = "run.source/point-fixed.json"
    recs[2]["source_profile"] = "run.source/point-shared.json"  # never written
    doc["records"] = recs
    (tmp / "run.json").write_text(json.dumps(doc))
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        rc = report.run([str(tmp / "run.json"), "-o", str(tmp / "out"), "--format", "html"])
    assert rc == 0, err.getvalue()
    return tmp / "out", err.getvalue(), prof


def test_report_writes_each_profile_under_source_stem(report_dir):
    out, _, prof = report_dir
    folder = out / "source" / "point-fixed"
    slug = source_report.kernel_slug(prof["kernels"][0]["name"])
    for name in ("index.html", f"{slug}.source.html", f"{slug}.divergence.png",
                 f"{slug}.divergence.svg", f"{slug}.hotspots.png", f"{slug}.hotspots.svg"):
        assert (folder / name).is_file(), name
    assert not (out / "source" / "point-shared").exists()


def test_report_links_and_images_resolve(report_dir):
    out, _, prof = report_dir
    root, text = parse_html(out / "report.html")
    hrefs = [a.attrs["href"] for a in root.find_all("a")]
    for h in hrefs:
        if not h.startswith("#"):
            assert not re.match(r"[a-z]+:", h), h
            assert (out / h).is_file(), h
        else:
            assert root.find_all() and any(n.attrs.get("id") == h[1:] for n in root.find_all())
    for img in root.find_all("img"):
        src = img.attrs["src"]
        if src.startswith("data:"):
            assert src.startswith("data:image/png;base64,")
            assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
        else:
            assert (out / src).is_file(), src
    section = next(n for n in root.find_all("section") if n.attrs.get("id") == "source")
    links = [a.attrs["href"] for a in section.find_all("a")]
    slug = source_report.kernel_slug(prof["kernels"][0]["name"])
    assert f"source/point-fixed/{slug}.source.html" in links
    assert "source/point-fixed/index.html" in links
    charts = section.find_all("img", "source-chart")
    assert len(charts) == 2 * len(prof["kernels"])
    assert {img.parent.attrs["href"] for img in charts} == {
        f"source/point-fixed/{slug}.divergence.svg", f"source/point-fixed/{slug}.hotspots.svg"}


def test_report_notes_a_missing_profile_and_the_runners_reason(report_dir):
    out, stderr, _ = report_dir
    root, _ = parse_html(out / "report.html")
    section = next(n for n in root.find_all("section") if n.attrs.get("id") == "source")
    text = section.text()
    assert "run.source/point-shared.json: cannot read" in text
    assert "CPU variant: source-level profiling reads CUDA kernels" in text
    assert "point-shared.json" in stderr and "warning" in stderr


def test_results_reader_checks_source_profile_is_a_path(tmp_path):
    with open(os.path.join(DATA, "table2.json"), encoding="utf-8") as f:
        doc = json.load(f)
    doc["records"][1]["source_profile"] = 12
    path = tmp_path / "r.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(raylab_results.ResultsError, match=r"records\[1\]\.source_profile"):
        raylab_results.load(str(path))


def test_kernel_slugs_are_file_safe_and_unique():
    names = ["render_bvh<spheres, reflection> persistent", "render_bvh<spheres, reflection> "
             "persistent", "a" * 200, "a" * 199 + "b", "../../etc"]
    kernels = [source_profile.Kernel(index=i, name=n, function="", has_line_info=True,
                                     instructions=0, totals={}, stalls={}, lines=[],
                                     unattributed={}) for i, n in enumerate(names)]
    slugs = source_report.kernel_slugs(kernels)
    assert len(set(slugs)) == len(slugs)
    for s in slugs:
        assert re.fullmatch(r"[A-Za-z0-9_.-]+", s) and len(s) <= source_report.SLUG_CHARS + 4
        assert not s.startswith(".")


# ---------------------------------------------------------------------------------------------
# Profiles recorded on a GPU (data/source/h100/: raylab profile --source on an H100, 2026-12-17,
# at 6968804): the SASS pass and line mapping as the device gave them. Their sampling pass read
# no sample and their per-line check found no kernel-level value, the two faults that first run
# showed (fixed after it); the pages must still say so rather than fail.

H100 = os.path.join(SOURCE, "h100")


def test_recorded_cuda_fixed_profile_renders_every_line(tmp_path):
    doc = json.load(open(os.path.join(H100, "cuda-fixed-640x360.json"), encoding="utf-8"))
    prof = source_profile.parse_profile(doc)
    (kernel,) = prof.kernels
    assert kernel.name == "render_fixed" and kernel.has_line_info
    # The per-line instruction counts add up to the kernel's, less what no line claimed.
    inst = "smsp__sass_inst_executed"
    on_lines = sum(ln.counters.get(inst, 0) for ln in kernel.lines)
    assert on_lines + kernel.unattributed["counters"].get(inst, 0) == kernel.totals[inst]
    # The brute-force loop over spheres is where the time goes: its hottest lines are the
    # ray/sphere test's arithmetic and loop, in renderers/core.
    top = kernel.top_lines(inst, 5)
    assert all(ln.file.startswith("renderers/core/") for ln in top), [ln.file for ln in top]
    path = tmp_path / "render_fixed.html"
    path.write_text(source_report.kernel_page(prof, kernel, source_report.SourceFiles([])))
    root, text = parse_html(str(path))
    assert len(root.find_all("tr", "line")) == len([ln for ln in kernel.lines
                                                    if ln.has_instructions])
    assert "no sample" in text  # the sampling pass's reason, shown


def test_recorded_calibration_divergence_is_on_the_split_line():
    doc = json.load(open(os.path.join(H100, "calibration.json"), encoding="utf-8"))
    prof = source_profile.parse_profile(doc)
    (kernel,) = prof.kernels
    divergent = "smsp__sass_branch_targets_threads_divergent"
    lines = [ln for ln in kernel.lines if ln.counters.get(divergent, 0) > 0]
    assert len(lines) == 1 and lines[0].counters[divergent] == kernel.totals[divergent] > 0
    assert "lane < 16" in (lines[0].code or "")
