"""The report build: execute every notebook headless, convert to HTML, and index the results.

``robotnik-pin report [--out DIR] [--quick]``:

1. executes each notebook of ``notebooks/`` with nbclient in a fresh kernel, in a staging folder
   beside ``DIR`` (the notebooks write their CSV, PNG, animation and summary files there);
2. converts each executed notebook to one HTML page (nbconvert, figures embedded);
3. writes ``index.html`` linking every page, table and animation, with a one-line summary per case;
4. only then moves every file into ``DIR``, each with an atomic ``os.replace``.

A notebook that fails stops the build with its name, cell and error; ``DIR`` is left as it was.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from importlib import resources
from pathlib import Path

from .exceptions import RobotnikError
from .io import atomic_write_text

__all__ = ["NOTEBOOKS", "ReportError", "build_report", "notebook_paths"]

_ANSI = re.compile(r"\x1b\[[0-9;]*m")

#: The report's notebooks, in the order of the index.
NOTEBOOKS = ("robot", "case_A", "case_B", "case_C", "case_D", "paper_formulation")


class ReportError(RobotnikError):
    """A notebook failed to execute. Carries the notebook and the cell (1-based, as Jupyter shows)."""

    def __init__(self, message: str, *, notebook: str, cell: int | None = None) -> None:
        where = f"notebook {notebook}" + (f", cell {cell}" if cell is not None else "")
        super().__init__(f"{where}: {message}")
        self.notebook = notebook
        self.cell = cell


def notebook_paths(names: Sequence[str] = NOTEBOOKS) -> list[Path]:
    """Paths of the shipped notebooks (``robotnik_pin/notebooks``, the repo's ``notebooks/``)."""
    base = Path(str(resources.files("robotnik_pin").joinpath("notebooks")))
    return [base / f"{n}.ipynb" for n in names]


def _execute(path: Path, workdir: Path, quick: bool, timeout: int):
    import nbformat
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError

    nb = nbformat.read(path, as_version=4)
    env_backup = {k: os.environ.get(k) for k in ("ROBOTNIK_REPORT_DIR", "ROBOTNIK_REPORT_QUICK")}
    os.environ["ROBOTNIK_REPORT_DIR"] = str(workdir)
    os.environ["ROBOTNIK_REPORT_QUICK"] = "1" if quick else "0"
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(workdir)}})
    try:
        client.execute()
    except CellExecutionError as exc:
        cell = next((i + 1 for i, c in enumerate(nb.cells) if c.get("cell_type") == "code"
                     and any(o.get("output_type") == "error" for o in c.get("outputs", []))),
                    None)
        last = _ANSI.sub("", str(exc)).strip().splitlines()
        source = nb.cells[cell - 1].source.strip().splitlines()[0] if cell else ""
        raise ReportError(f"{last[-1] if last else repr(exc)} (in `{source}`)",
                          notebook=path.stem, cell=cell) from exc
    finally:
        for k, v in env_backup.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


def _to_html(nb, title: str) -> str:
    from nbconvert import HTMLExporter

    exporter = HTMLExporter(template_name="lab")
    exporter.exclude_input_prompt = True
    exporter.exclude_output_prompt = True
    body, _ = exporter.from_notebook_node(nb, resources={"metadata": {"name": title}})
    return body


def _fmt_pose(pose: dict[str, float]) -> str:
    return (f"x {pose['x']:.3f} m, y {pose['y']:.3f} m, z {pose['z']:.3f} m, "
            f"φ {pose['phi']:.3f} rad")


def _index(pages: list[str], summaries: list[dict], files: list[str], quick: bool) -> str:
    rows = []
    for s in summaries:
        links = " · ".join(f'<a href="{html.escape(f)}">{html.escape(role)}</a>'
                           for role, f in sorted(s["files"].items()) if role != "summary")
        rows.append(
            f"<tr><td><a href=\"{html.escape(s['name'])}.html\">{html.escape(s['title'])}</a></td>"
            f"<td>{html.escape(s['mode'])}</td><td>{s['duration']:.2f} s</td>"
            f"<td>{html.escape(_fmt_pose(s['final_pose']))}</td>"
            f"<td>{s['max_residual']:.1e}</td><td>{s['mean_iterations']:.2f}</td>"
            f"<td>{s['us_per_configuration']:.0f}</td><td>{links}</td></tr>")
    page_links = "\n".join(f'<li><a href="{html.escape(p)}">{html.escape(p[:-5])}</a></li>'
                           for p in pages)
    other = "\n".join(f'<li><a href="{html.escape(f)}">{html.escape(f)}</a></li>'
                      for f in files)
    mode = " (quick: short durations)" if quick else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>robotnik_pin reports</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:75em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:.3em .6em;text-align:left}}th{{background:#eee}}</style>
</head><body>
<h1>robotnik_pin — reports{html.escape(mode)}</h1>
<p>Built {html.escape(time.strftime('%Y-%m-%d %H:%M:%S'))}.
Each page is an executed notebook; the figures are the PNG files the CLI writes.</p>
<h2>Cases</h2>
<table><tr><th>case</th><th>mode</th><th>duration</th><th>final pose of rod 1</th>
<th>max ‖Φ‖∞</th><th>mean Newton iterations</th><th>µs / configuration</th><th>files</th></tr>
{chr(10).join(rows)}
</table>
<h2>Pages</h2>
<ul>
{page_links}
</ul>
<h2>All files</h2>
<ul>
{other}
</ul>
</body></html>
"""


def build_report(
    out: str | Path = "reports",
    *,
    quick: bool = False,
    notebooks: Sequence[Path] | None = None,
    progress: Callable[[str], None] | None = None,
    timeout: int = 1800,
) -> Path:
    """Execute the notebooks and write the report into ``out``; returns ``out/index.html``.

    Args:
        out: Output directory (created).
        quick: Short durations (CI).
        notebooks: Notebook files; default :func:`notebook_paths`.
        progress: Called with one line per step; default prints to stderr.
        timeout: Per-cell timeout (s).

    Raises:
        ReportError: a notebook failed (its name, cell and error); ``out`` is left untouched.
    """
    say = progress or (lambda msg: print(msg, file=sys.stderr, flush=True))
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    paths = list(notebooks) if notebooks is not None else notebook_paths()
    for p in paths:
        if not p.is_file():
            raise ReportError("notebook file not found", notebook=str(p))
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}-staging-", dir=out.parent))
    try:
        pages = []
        t_all = time.perf_counter()
        for k, path in enumerate(paths, 1):
            t0 = time.perf_counter()
            say(f"[{k}/{len(paths)}] executing {path.name} ...")
            nb = _execute(path, staging, quick, timeout)
            page = f"{path.stem}.html"
            (staging / page).write_text(_to_html(nb, path.stem))
            pages.append(page)
            say(f"[{k}/{len(paths)}] {path.name} done in {time.perf_counter() - t0:.1f} s")
        summaries = [json.loads(p.read_text()) for p in sorted(staging.glob("*.summary.json"))]
        files = sorted(p.name for p in staging.iterdir() if p.is_file()
                       and p.name not in pages and not p.name.endswith(".summary.json"))
        atomic_write_text(staging / "index.html", _index(pages, summaries, files, quick))
        out.mkdir(parents=True, exist_ok=True)
        for p in sorted(staging.iterdir()):
            if p.is_file():
                os.replace(p, out / p.name)
        say(f"report written to {out / 'index.html'} in {time.perf_counter() - t_all:.1f} s")
        return out / "index.html"
    finally:
        shutil.rmtree(staging, ignore_errors=True)
