"""The report build: notebooks without outputs, executed pages, resolving links, safe failures."""

from __future__ import annotations

import base64
import re
from html.parser import HTMLParser
from pathlib import Path

import nbformat
import pytest

from robotnik_pin.cli import main
from robotnik_pin.reports import NOTEBOOKS, ReportError, build_report, notebook_paths

REPO = Path(__file__).resolve().parents[1]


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


class _Links(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        for key, value in attrs:
            if key in ("href", "src") and value and tag in ("a", "iframe", "img", "link",
                                                            "script"):
                self.links.append(value)


def _local_links(html_text: str) -> list[str]:
    parser = _Links()
    parser.feed(html_text)
    return [u for u in parser.links
            if not u.startswith(("data:", "#", "http://", "https://", "mailto:"))]


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    """`robotnik-pin report --quick`, the command CI runs, with its progress lines."""
    out = tmp_path_factory.mktemp("rep") / "reports"
    capture = pytest.MonkeyPatch()
    lines: list[str] = []
    import robotnik_pin.reports as reports

    real = reports.build_report
    capture.setattr(reports, "build_report",
                    lambda *a, **k: real(*a, **{**k, "progress": lines.append}))
    try:
        assert main(["report", "--quick", "--out", str(out)]) == 0
    finally:
        capture.undo()
    return out, out / "index.html", lines


def test_quick_report_builds_and_every_link_resolves(quick_report):
    out, index, lines = quick_report
    assert index == out / "index.html"
    assert any("executing" in ln for ln in lines) and "report written" in lines[-1]
    text = index.read_text()
    links = _local_links(text)
    for name in NOTEBOOKS:
        assert f"{name}.html" in links
    for case in "ABCD":
        assert f"case_{case}_animation.html" in links and f"case_{case}.csv" in links
    for page in [index, *out.glob("*.html")]:
        for link in _local_links(page.read_text()):
            assert (page.parent / link).is_file(), (page.name, link)
    assert not list(out.parent.glob(".reports-staging-*"))


def test_index_summarises_each_case(quick_report):
    _, index, _ = quick_report
    text = index.read_text()
    for case in "ABCD":
        row = re.search(rf'<tr><td><a href="case_{case}\.html">(.*?)</tr>', text)
        assert row, case
        assert "final pose" not in row.group(1) and " m, y " in row.group(1)
        residual = float(re.findall(r"<td>([0-9.]+e[-+][0-9]+)</td>", row.group(1))[0])
        assert residual <= 1e-10


def test_case_report_figure_is_the_cli_figure(quick_report, tmp_path):
    """One plotting code path: the PNG in the page is the PNG the CLI writes."""
    out, _, _ = quick_report
    page = (out / "case_A.html").read_text()
    embedded = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    written = (out / "case_A.png").read_bytes()
    assert any(base64.b64decode(e) == written for e in embedded)
    assert main(["case", "A", "--duration", "2", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "case_A.png").read_bytes() == written


def test_failing_notebook_leaves_the_report_as_it_was(tmp_path):
    out = tmp_path / "reports"
    out.mkdir()
    good = out / "index.html"
    good.write_text("the good report")
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell("# broken"),
                nbformat.v4.new_code_cell("x = 1"),
                nbformat.v4.new_code_cell("raise ValueError('boom in cell three')")]
    bad = tmp_path / "broken.ipynb"
    nbformat.write(nb, bad)
    ok = notebook_paths(["robot"])
    with pytest.raises(ReportError, match="boom in cell three") as err:
        build_report(out, quick=True, notebooks=[*ok, bad], progress=lambda _: None)
    assert err.value.notebook == "broken" and err.value.cell == 3
    assert good.read_text() == "the good report"
    assert [p.name for p in out.iterdir()] == ["index.html"]
    assert not list(tmp_path.glob(".reports-staging-*"))
