"""The report build and the notebooks.

Notebooks committed without outputs, showing the user's API and running in place without writing
beside themselves; JupyterLab installed; pages that reference and fetch nothing (statically and in
headless Chromium with the network shut); readable tables; one definition of µs per
configuration; the index checked against the CSV files it links; progress bar; no kernel warning;
the README of ``reports/`` kept; a failing notebook leaves the report as it was.
"""

from __future__ import annotations

import base64
import html
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from html.parser import HTMLParser
from importlib.metadata import version
from pathlib import Path
from typing import Any, ClassVar

import nbformat
import numpy as np
import pandas as pd
import pytest

from robotnik_pin.cli import main
from robotnik_pin.views import reporting, timing
from robotnik_pin.views.reporting import FILE_LABELS, readable
from robotnik_pin.views.reports import KEPT, NOTEBOOKS, ReportError, build_report, notebook_paths

REPO = Path(__file__).resolve().parents[1]
IN_CLONE = (REPO / ".git").exists() and shutil.which("git") is not None


def _tiny_notebook(path: Path, *sources: str) -> Path:
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("# tiny"),
                *(nbformat.v4.new_code_cell(s) for s in sources)]
    nbformat.write(nb, path)
    return path


# --------------------------------------------------------------------------------------------------
# The notebooks as committed
# --------------------------------------------------------------------------------------------------


def test_committed_notebooks_carry_no_outputs():
    paths = sorted((REPO / "notebooks").glob("*.ipynb"))
    assert {p.stem for p in paths} == set(NOTEBOOKS)
    for p in paths:
        nb = nbformat.read(p, as_version=4)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert cell.outputs == [], (p.name, cell.source[:40])
                assert cell.execution_count is None, p.name


def test_notebooks_are_shipped_in_the_package():
    for p in notebook_paths():
        assert p.is_file(), p


@pytest.mark.parametrize("case", "ABCD")
def test_case_notebooks_show_the_api_a_user_adapts(case):
    nb = nbformat.read(REPO / "notebooks" / f"case_{case}.ipynb", as_version=4)
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    grid = "case.times(0.01)" if case == "D" else "rp.time_grid(case.duration, 0.01)"
    for call in ("rp.load_robot(", f'rp.case_motion("{case}"', "rp.simulate(robot, case.motion",
                 grid, "traj.to_frame()", "traj.q[k], traj.v[k], traj.a[k]",
                 "pin.forwardKinematics(model, data, q, v, a)", "pin.centerOfMass(",
                 "pin.rnea(model, data, q, v, a)", "data.oMf[wheel]"):
        assert call in code, (case, call)
    assert "run_case(" not in code  # the one-call helper hides the API: not in the notebooks


@pytest.mark.parametrize("case", "ABCD")
def test_case_notebook_solves_the_full_case(case, tmp_path, monkeypatch):
    """The notebook's first code cell (the API) at full length, as `robotnik-pin report` runs it.

    The grid covers the case's whole duration (A–C 10 s, D its whole path) in steps of 0.01 s.
    """
    monkeypatch.setenv("ROBOTNIK_REPORT_DIR", str(tmp_path))
    monkeypatch.setenv("ROBOTNIK_REPORT_QUICK", "0")
    nb = nbformat.read(REPO / "notebooks" / f"case_{case}.ipynb", as_version=4)
    first = next(c.source for c in nb.cells if c.cell_type == "code")
    namespace: dict[str, Any] = {}
    exec(compile(first, f"case_{case}.ipynb", "exec"), namespace)
    traj, duration = namespace["traj"], namespace["case"].duration
    assert duration == (pytest.approx(19.9, abs=0.01) if case == "D" else 10.0)  # docs/cases.md
    np.testing.assert_allclose(np.diff(traj.t), 0.01, rtol=0, atol=1e-12)
    assert traj.t[0] == 0.0 and traj.t[-1] <= duration + 1e-9 < traj.t[-1] + 0.01
    assert traj.residual.max() <= 1e-10


def test_jupyter_lab_runs_from_the_install():
    """`jupyter lab` works after `pip install -e '.[dev]'`: the script beside the interpreter."""
    jupyter = Path(sys.executable).parent / "jupyter"
    assert jupyter.is_file(), jupyter
    res = subprocess.run([str(jupyter), "lab", "--version"], capture_output=True, text=True,
                         timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == version("jupyterlab")


def _tree(folder: Path) -> dict[str, float]:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*")}


@pytest.mark.skipif(not IN_CLONE, reason="needs a git clone of the repository")
def test_notebook_runs_in_place_and_writes_nothing_beside_itself(monkeypatch):
    """Run case_C.ipynb as a user would (kernel in the notebooks folder, no report variables).

    The folder gains, loses and changes no file, `git status` of it stays as it was, the files go to
    the ignored `out/notebooks/` (git itself says it is ignored), and the CSV there is the run's:
    2 s at dt = 0.01 s in quick mode, so 201 rows.
    """
    folder = (REPO / "notebooks").resolve()
    assert folder == REPO / "robotnik_pin" / "notebooks"

    def git_status() -> str:
        return subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--ignored",
                               "--", str(folder)], capture_output=True, text=True,
                              check=True).stdout

    before, status = _tree(folder), git_status()
    monkeypatch.delenv("ROBOTNIK_REPORT_DIR", raising=False)
    monkeypatch.setenv("ROBOTNIK_REPORT_QUICK", "1")
    monkeypatch.chdir(folder)
    started = time.time()
    from nbclient import NotebookClient

    nb = nbformat.read(folder / "case_C.ipynb", as_version=4)
    NotebookClient(nb, kernel_name="python3", timeout=600,
                   resources={"metadata": {"path": str(folder)}}).execute()
    assert _tree(folder) == before
    assert git_status() == status  # unchanged (clean in a fresh clone)
    out = reporting.default_output_dir()
    assert out == REPO / "out" / "notebooks"
    ignored = subprocess.run(["git", "-C", str(REPO), "check-ignore", "-q", str(out / "x.csv")],
                             check=False)
    assert ignored.returncode == 0, "out/notebooks is not ignored by git"
    csv = out / "case_C.csv"
    assert csv.stat().st_mtime >= started - 1
    frame = pd.read_csv(csv)
    assert len(frame) == 201 and frame["t"].iloc[-1] == pytest.approx(2.0, abs=1e-12)
    # the animation, whose file is not beside the notebook, is embedded in the output itself
    last = nb.cells[-1].outputs[0]["data"]["text/html"]
    assert "srcdoc=" in last and "case_C_animation.html" not in last


# --------------------------------------------------------------------------------------------------
# Readable numbers and the one timing
# --------------------------------------------------------------------------------------------------


def test_readable_rounds_and_labels():
    raw = pd.DataFrame({"x": [-9.495568e-66, 0.1234567891, -0.0], "phi": [1.0, -2.5e-7, 3e-13],
                        "name": ["a", "b", "c"]}, index=pd.Index([0.0, 0.5, 1.0], name="t"))
    out = readable(raw, "velocity")
    assert list(out.columns) == ["x [m/s]", "φ [rad/s]", "name"]
    assert out.index.name == "t [s]"
    np.testing.assert_array_equal(out["x [m/s]"].to_numpy(), [0.0, 0.123457, 0.0])
    np.testing.assert_array_equal(out["φ [rad/s]"].to_numpy(), [1.0, 0.0, 0.0])
    assert not np.signbit(out["x [m/s]"].to_numpy()).any()  # no "-0.000000"
    text = out._repr_html_()  # what a notebook shows: every float with 6 decimals
    assert "e-" not in text and "<td>0.123457</td>" in text
    assert "<td>1.000000</td>" in text and "<td>0.000000</td>" in text and "-0.0" not in text
    assert "1.000000" in repr(out)
    assert raw["x"].iloc[1] == 0.1234567891  # the input is untouched


def test_time_simulation_is_the_median_per_configuration(monkeypatch):
    """A fake clock and a fake simulator: calls of 3, 9 and 5 s on 4 configurations."""
    clock = [0.0]
    durations = iter([3.0, 9.0, 5.0])
    calls: list[tuple] = []

    class Fake:
        t = np.arange(4.0)

    def simulator(robot, motion, times, **options):
        calls.append((robot, motion, times, options))
        clock[0] += next(durations)
        return Fake()

    monkeypatch.setattr(timing, "perf_counter", lambda: clock[0])
    res = timing.time_simulation("robot", "motion", "times", runs=3, simulator=simulator,
                                 name="n")
    assert res.seconds == (3.0, 9.0, 5.0) and res.configurations == 4
    assert res.us_per_configuration == 5.0 / 4 * 1e6
    assert res.spread_us == (3.0 / 4 * 1e6, 9.0 / 4 * 1e6)
    assert calls == [("robot", "motion", "times", {"name": "n"})] * 3
    assert "median of 3 calls" in res.definition
    for bad in (0, -1, 1.5, True):
        with pytest.raises(timing.InputError, match="runs"):
            timing.time_simulation("r", "m", "t", runs=bad, simulator=simulator)


def test_benchmark_prints_the_same_definition():
    res = subprocess.run([sys.executable, str(REPO / "benchmarks" / "bench_cases.py"), "--runs",
                          "1", "--duration", "0.05", "--cases", "A"], capture_output=True,
                         text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[0] == timing.DEFINITION.format(runs=1)
    rows = [ln.split() for ln in res.stdout.splitlines() if ln.startswith("A ")]
    assert [r[2] for r in rows] == ["pinocchio", "paper"]
    assert all(int(r[1]) == 6 and float(r[3]) > 0 for r in rows)  # 0.05 s at dt = 0.01 s


# --------------------------------------------------------------------------------------------------
# The quick report, built once
# --------------------------------------------------------------------------------------------------


class _Refs(HTMLParser):
    """Every URL a page would load (and, separately, the links it only navigates to)."""

    LOADS: ClassVar[set[tuple[str, str]]] = {
        ("script", "src"), ("link", "href"), ("img", "src"), ("iframe", "src"), ("source", "src"),
        ("video", "src"), ("audio", "src"), ("embed", "src"), ("object", "data"), ("input", "src"),
        ("track", "src"), ("video", "poster")}

    def __init__(self) -> None:
        super().__init__()
        self.loads: list[str] = []
        self.links: list[str] = []
        self._css: list[str] = []
        self._in_style = False

    def handle_starttag(self, tag, attrs):
        for key, value in attrs:
            if value is None:
                continue
            if (tag, key) in self.LOADS:
                self.loads.append(value)
            elif tag == "a" and key == "href":
                self.links.append(value)
            elif key == "style":
                self._css.append(value)
            elif key == "srcset":
                self.loads.extend(part.split()[0] for part in value.split(",") if part.strip())
        self._in_style = tag == "style"

    def handle_endtag(self, tag):
        self._in_style = False

    def handle_data(self, data):
        if self._in_style:
            self._css.append(data)

    def css_urls(self) -> list[str]:
        css = re.sub(r"/\*.*?\*/", "", "\n".join(self._css), flags=re.S)
        return (re.findall(r"url\(\s*['\"]?([^'\")]+)", css)
                + re.findall(r"@import\s+['\"]([^'\"]+)", css))


def _refs(text: str) -> _Refs:
    parser = _Refs()
    parser.feed(text)
    parser.close()
    return parser


def _remote(url: str) -> bool:
    return url.strip().lower().startswith(("http:", "https:", "//", "ws:", "wss:", "ftp:"))


def test_reference_detector_sees_remote_loads():
    """The control: each way a page could fetch something is caught."""
    page = ('<link href="https://cdn.example/x.css"><script src="http://cdn.example/r.js"></script>'
            '<img srcset="https://a.example/1.png 1x"><iframe src="//b.example/"></iframe>'
            '<style>/* https://only.a.comment */ @import "https://c.example/i.css";'
            ' body{background:url(https://d.example/bg.png)}</style>'
            '<div style="background:url(\'http://e.example/s.png\')"></div>'
            '<a href="https://navigation.example/">a link is not a load</a>')
    refs = _refs(page)
    remote = [u for u in [*refs.loads, *refs.css_urls()] if _remote(u)]
    assert len(remote) == 7, remote
    assert refs.links == ["https://navigation.example/"]


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    """`robotnik-pin report --quick`, the command CI runs, into a folder that holds a README."""
    out = tmp_path_factory.mktemp("rep") / "reports"
    out.mkdir()
    readme = out / "README.md"
    readme.write_bytes(b"# reports/\n\nkept by the build\n")
    assert main(["report", "--quick", "--out", str(out)]) == 0
    return out, out / "index.html"


def _pages(out: Path) -> list[Path]:
    return sorted(p for p in out.glob("*.html"))


def test_quick_report_builds_and_every_link_resolves(quick_report):
    out, index = quick_report
    text = index.read_text()
    refs = _refs(text)
    for name in NOTEBOOKS:
        assert f"{name}.html" in refs.links
    for case in "ABCD":
        assert f"case_{case}_animation.html" in refs.links and f"case_{case}.csv" in refs.links
    for page in _pages(out):
        r = _refs(page.read_text())
        for link in [*r.links, *r.loads]:
            if not link.startswith(("data:", "#")) and not _remote(link):
                assert (page.parent / link).is_file(), (page.name, link)
    assert not list(out.parent.glob(".reports-staging-*"))
    assert (out / "README.md").read_bytes() == b"# reports/\n\nkept by the build\n"


def test_no_page_references_anything_external(quick_report):
    """No URL a page would load is remote, in any page (notebooks, index, animations)."""
    out, _ = quick_report
    pages = _pages(out)
    assert {p.name for p in pages} >= {f"{n}.html" for n in NOTEBOOKS} | {"index.html"}
    for page in pages:
        text = page.read_text()
        refs = _refs(text)
        remote = [u for u in [*refs.loads, *refs.css_urls()] if _remote(u)]
        assert remote == [], (page.name, remote)
        if page.name.endswith("_animation.html") or page.name == "robot_points.html":
            continue  # meshcat's inlined bundle carries namespace strings; Chromium checks those
        # the notebook pages and the index: no remote URL at all, but in comments and <a href>
        bare = re.sub(r"<!--.*?-->|/\*.*?\*/", "", text, flags=re.S)
        bare = re.sub(r"""<a\s[^>]*href=("[^"]*"|'[^']*')""", "<a", bare)
        assert not re.findall(r"(?:https?:)?//[a-z0-9.-]+\.[a-z]{2,}", bare, flags=re.I), page.name
        assert "require.min.js" not in text and "MathJax" not in text and "mermaid" not in text


def test_index_summarises_each_case_from_its_files(quick_report):
    """Each index row against the CSV it links: duration, configurations, final pose of rod 1."""
    out, index = quick_report
    text = index.read_text()
    for case in "ABCD":
        row = re.search(rf'<tr><td><a href="case_{case}\.html">(.*?)</tr>', text, flags=re.S)
        assert row, case
        cells = re.findall(r"<td class=n>([^<]*)</td>", row.group(1))
        duration, configs, x, y, z, phi, residual, iterations, us = cells
        frame = pd.read_csv(out / f"case_{case}.csv")
        assert configs == str(len(frame))  # an integer, not 2.01e+02
        assert float(duration) == pytest.approx(frame["t"].iloc[-1], abs=5e-3)
        for value, col in ((x, "x_1"), (y, "y_1"), (z, "z_1"), (phi, "phi_1")):
            assert float(value) == pytest.approx(frame[col].iloc[-1], abs=5e-4), (case, col)
        assert float(residual) <= 1e-10
        assert 0 <= float(iterations) <= 20
        summary = json.loads((out / f"case_{case}.summary.json").read_text())
        seconds = summary["timing_seconds"]
        assert len(seconds) == reporting.TIMING_RUNS
        assert float(us) == pytest.approx(statistics.median(seconds) / len(frame) * 1e6, abs=0.5)
    assert timing.DEFINITION.format(runs=reporting.TIMING_RUNS) in text.replace("&#x27;", "'")


def test_index_shows_human_labels(quick_report):
    _, index = quick_report
    text = index.read_text()
    for key in ("path_png", "summary", ">csv<", ">png<", ">animation<", "final_pose"):
        assert key not in text, key
    assert not re.search(r"\bphi(_\d+)?\b", text)  # no raw column names ("uphill" is fine)
    anchors = [html.unescape(a) for a in re.findall(r'<a href="[^"]*">([^<]*)</a>', text)]
    labels = set(FILE_LABELS.values())
    assert {"table (CSV)", "the paper's graphs (PNG)", "path seen from above (PNG)",
            "animation (HTML)"} <= set(anchors)
    for a in anchors:
        assert a in labels or a.startswith(("Case ", "The ")) or "." in a, a


def test_case_page_tables_are_readable(quick_report):
    """No lone exponent in the point tables; units in the headers; counts as integers."""
    out, _ = quick_report
    page = (out / "case_C.html").read_text()
    tables = re.findall(r"<table.*?</table>", page, flags=re.S)
    headers = " ".join(re.findall(r"<th[^>]*>([^<]*)</th>", page))
    for unit in ("x [m]", "φ [rad]", "x [m/s]", "ψ [rad/s]", "t [s]"):
        assert unit in headers, unit
    cells = [c for t in tables for c in re.findall(r"<td>([^<]*)</td>", t)]
    numeric = [c for c in cells if re.fullmatch(r"-?[0-9.e+-]+", c.strip())]
    assert len(numeric) > 17 * 6
    exponents = [c for c in numeric if "e" in c]
    assert all(re.fullmatch(r"\d\.\de-\d\d", c) for c in exponents), exponents  # residuals only
    stats = re.search(r"<th>configurations</th>\s*<td>([^<]*)</td>", page)
    assert stats and stats.group(1) == "201"
    assert "{" not in "".join(cells)  # no dict printed raw
    point_tables = [t for t in tables if "x [m/s]" in t or "x [m]" in t]
    assert len(point_tables) >= 2
    for t in point_tables:  # a stated precision: 6 decimals in every cell of every point table
        values = [c for c in re.findall(r"<td>([^<]*)</td>", t)
                  if re.fullmatch(r"[-+0-9.e]+", c.strip())]
        assert values and all(re.fullmatch(r"-?\d+\.\d{6}", v) for v in values), values[:20]
    assert "µs per configuration: wall time of one simulate() call" in page


def test_case_report_figure_is_the_cli_figure(quick_report, tmp_path):
    """One plotting code path: the PNG in the page is the PNG the CLI writes."""
    out, _ = quick_report
    page = (out / "case_A.html").read_text()
    embedded = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    written = (out / "case_A.png").read_bytes()
    assert any(base64.b64decode(e) == written for e in embedded)
    assert main(["case", "A", "--duration", "2", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "case_A.png").read_bytes() == written


# --------------------------------------------------------------------------------------------------
# In Chromium with the network shut
# --------------------------------------------------------------------------------------------------


def _chromium_tools():
    try:
        from test_viz import CHROMIUM, LOCAL_SCHEMES, DevTools, _is_loopback, chromium_argv, netlog_traffic
    except ImportError:  # pragma: no cover - the helpers live beside this file
        return None
    return CHROMIUM, LOCAL_SCHEMES, DevTools, _is_loopback, chromium_argv, netlog_traffic


@pytest.mark.skipif(shutil.which("chromium") is None and shutil.which("chromium-browser") is None,
                    reason="Chromium is not installed (apt-get install chromium); the browser "
                           "test needs /usr/bin/chromium")
def test_every_page_loads_offline_in_chromium(quick_report, tmp_path):
    """Every report page, opened from file:// with the network shut, requests nothing.

    The DevTools Network domain sees only file:/data:/about:/blob: requests from each page and
    its frames (the animation iframes included); a control page with a remote image proves the
    detector works; the net log of the whole browser has no DNS query and no socket to
    anything but loopback.
    """
    import socket

    tools = _chromium_tools()
    assert tools is not None
    chromium, local_schemes, devtools, is_loopback, chromium_argv, netlog_traffic = tools
    out, _ = quick_report
    pages = _pages(out)
    control = tmp_path / "control.html"
    control.write_text('<!DOCTYPE html><img src="http://robotnik-pin-control.invalid/x.png">')
    netlog = tmp_path / "netlog.json"
    blackhole = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    blackhole.bind(("127.0.0.1", 0))  # bound, never listening: connections are refused
    browser = devtools(chromium_argv(chromium, tmp_path / "profile", netlog,
                                     blackhole.getsockname()[1]), tmp_path / "chromium.log")
    requested: dict[str, list[str]] = {}
    try:
        target = browser.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        sess = browser.call("Target.attachToTarget",
                            {"targetId": target, "flatten": True})["sessionId"]
        for method in ("Network.enable", "Page.enable"):
            browser.call(method, session=sess)

        def load(page: Path) -> list[dict[str, Any]]:
            first = len(browser.events)
            browser.call("Page.navigate", {"url": page.as_uri()}, sess)
            browser.wait_event("Page.loadEventFired", timeout=60)
            return browser.events[first:]

        for page in [*pages, control]:
            events = load(page)
            requested[page.name] = [e["params"]["request"]["url"] for e in events
                                    if e.get("method") == "Network.requestWillBeSent"]
            assert not [e for e in events if e.get("method") == "Network.webSocketCreated"]
    finally:
        browser.close()
        blackhole.close()
    for page in pages:
        urls = requested[page.name]
        assert page.as_uri() in urls, page.name  # the detector sees the page's own load
        assert all(u.startswith(local_schemes) for u in urls), (page.name, urls)
    assert (out / "case_C_animation.html").as_uri() in requested["case_C.html"]  # its iframe
    assert "http://robotnik-pin-control.invalid/x.png" in requested["control.html"]
    traffic = netlog_traffic(netlog)
    assert "http://robotnik-pin-control.invalid/x.png" in traffic["urls"]
    assert traffic["dns"] == [], traffic["dns"]
    assert all(is_loopback(a) for a in traffic["tcp"]), traffic["tcp"]
    assert all(is_loopback(a) for a in traffic["udp"]), traffic["udp"]


# --------------------------------------------------------------------------------------------------
# The build itself: progress, kernel warning, kept files, failures
# --------------------------------------------------------------------------------------------------


def _kernel_children() -> list[str]:
    """Command lines of the ipykernel processes whose parent is this process (Linux /proc)."""
    found = []
    for proc in Path("/proc").iterdir():
        try:
            ppid = int((proc / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == os.getpid() and "ipykernel" in cmd:
            found.append(cmd)
    return found


def test_build_shows_progress_and_no_kernel_warning(tmp_path, capfd):
    """A tqdm bar on stderr when asked, nothing when not; no "TCP without encryption" warning.

    The control: the same notebook run by a plain nbclient client (TCP) prints the warning on
    the same stderr, so the capture would see it. The build leaves no kernel running.
    """
    from nbclient import NotebookClient

    nb_path = _tiny_notebook(tmp_path / "tiny.ipynb", "1 + 1")
    NotebookClient(nbformat.read(nb_path, as_version=4), kernel_name="python3").execute()
    assert "without encryption" in capfd.readouterr().err

    build_report(tmp_path / "a", notebooks=[nb_path], progress=True)
    assert _kernel_children() == []  # the build shut its kernel down
    err = capfd.readouterr().err
    assert "1/1" in err and "notebook" in err and "100%" in err
    assert "without encryption" not in err

    build_report(tmp_path / "b", notebooks=[nb_path], progress=False)
    assert capfd.readouterr().err == ""
    build_report(tmp_path / "c", notebooks=[nb_path])  # None: stderr is not a terminal here
    assert capfd.readouterr().err == ""
    assert not list(Path(tempfile.gettempdir()).glob(f"robotnik-kernel-{os.getpid()}-*"))


def test_build_never_replaces_the_readme(tmp_path):
    """A notebook that writes README.md beside itself does not replace reports/README.md."""
    out = tmp_path / "reports"
    out.mkdir()
    (out / "README.md").write_bytes(b"the README of reports/\n")
    (out / "old.csv").write_text("kept too")
    nb_path = _tiny_notebook(tmp_path / "writer.ipynb",
                             "from pathlib import Path\n"
                             "Path('README.md').write_text('overwritten')\n"
                             "Path('new.csv').write_text('new')")
    build_report(out, notebooks=[nb_path], progress=False)
    assert "README.md" in KEPT
    assert (out / "README.md").read_bytes() == b"the README of reports/\n"
    assert (out / "new.csv").read_text() == "new" and (out / "old.csv").read_text() == "kept too"
    assert (out / "index.html").is_file() and (out / "writer.html").is_file()


@pytest.mark.skipif(not IN_CLONE, reason="needs a git clone of the repository")
def test_reports_folder_in_the_clone():
    """reports/README.md is tracked, and everything else in reports/ is ignored."""
    tracked = subprocess.run(["git", "-C", str(REPO), "ls-files", "reports"],
                             capture_output=True, text=True, check=True).stdout.split()
    assert tracked == ["reports/README.md"]
    for name, ignored in (("reports/index.html", True), ("reports/case_A.csv", True),
                          ("reports/README.md", False)):
        res = subprocess.run(["git", "-C", str(REPO), "check-ignore", "-q", "--no-index", name],
                             check=False)
        assert (res.returncode == 0) is ignored, name
    text = (REPO / "reports" / "README.md").read_text()
    assert "robotnik-pin report" in text and "index.html" in text


def test_killed_build_leaves_the_report_and_the_next_build_cleans_up(tmp_path):
    """SIGKILL a real build (and its kernel) in the middle of a notebook.

    The output folder is byte for byte as it was; the staging folder and the kernel socket
    folder the killed build left are removed by the next build, which leaves no staging folder of
    its own and a new report; the staging folder of a build still running (this process's pid) is
    left alone.
    """
    import signal

    out = tmp_path / "reports"
    out.mkdir()
    (out / "index.html").write_bytes(b"the good report")
    slow = _tiny_notebook(tmp_path / "slow.ipynb",
                          "from pathlib import Path\nPath('partial.csv').write_text('half')",
                          "import time\ntime.sleep(120)")
    code = ("from pathlib import Path\nfrom robotnik_pin.views.reports import build_report\n"
            f"build_report(Path({str(out)!r}), notebooks=[Path({str(slow)!r})], progress=False)")
    proc = subprocess.Popen([sys.executable, "-c", code], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not list(tmp_path.glob(".reports-staging-*/partial.csv")):
            assert proc.poll() is None and time.monotonic() < deadline, "the build did not start"
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    left = list(tmp_path.glob(".reports-staging-*"))
    assert len(left) == 1 and (left[0] / "partial.csv").is_file()
    sockets = list(Path(tempfile.gettempdir()).glob(f"robotnik-kernel-{proc.pid}-*"))
    assert len(sockets) == 1  # the killed build's kernel sockets
    assert [p.name for p in out.iterdir()] == ["index.html"]
    assert (out / "index.html").read_bytes() == b"the good report"
    running = tmp_path / f".reports-staging-{os.getpid()}-running"
    running.mkdir()
    build_report(out, notebooks=[_tiny_notebook(tmp_path / "ok.ipynb", "1")], progress=False)
    assert list(tmp_path.glob(".reports-staging-*")) == [running]
    assert not sockets[0].exists()
    assert sorted(p.name for p in out.iterdir()) == ["index.html", "ok.html"]
    assert (out / "index.html").read_bytes() != b"the good report"


def test_failing_notebook_leaves_the_report_as_it_was(tmp_path):
    out = tmp_path / "reports"
    out.mkdir()
    good = out / "index.html"
    good.write_text("the good report")
    bad = _tiny_notebook(tmp_path / "broken.ipynb", "x = 1",
                         "raise ValueError('boom in cell three')")
    ok = notebook_paths(["robot"])
    with pytest.raises(ReportError, match="boom in cell three") as err:
        build_report(out, quick=True, notebooks=[*ok, bad], progress=False)
    assert err.value.notebook == "broken" and err.value.cell == 3
    assert good.read_text() == "the good report"
    assert [p.name for p in out.iterdir()] == ["index.html"]
    assert not list(tmp_path.glob(".reports-staging-*"))


def test_the_kernel_process_stderr_stays_off_the_terminal(tmp_path, capfd):
    """What the kernel process writes to its own fd 2 (libzmq's shutdown noise, say) goes to the
    kernel's log, not to the user's stderr; the cells' outputs still reach the notebook."""
    nb_path = _tiny_notebook(tmp_path / "noisy.ipynb",
                             "import os\nos.write(2, b'LOW-LEVEL' + b' NOISE\\n')\nprint('cell output')")
    build_report(tmp_path / "out", notebooks=[nb_path], progress=False)
    assert capfd.readouterr().err == ""
    page = (tmp_path / "out" / "noisy.html").read_text()
    assert "cell output" in page and "LOW-LEVEL NOISE" not in page


def test_a_dead_kernel_is_reported_with_its_last_words(tmp_path):
    """A kernel that dies mid-notebook gives ReportError naming the notebook and the kernel's own
    last stderr lines, and the report folder is not created."""
    nb_path = _tiny_notebook(tmp_path / "dies.ipynb",
                             "import os\nos.write(2, b'famous last' + b' words\\n')\nos._exit(3)")
    with pytest.raises(ReportError, match="dies") as err:
        build_report(tmp_path / "out", notebooks=[nb_path], progress=False)
    assert "kernel died" in str(err.value) and "famous last words" in str(err.value)
    assert not (tmp_path / "out").exists()
