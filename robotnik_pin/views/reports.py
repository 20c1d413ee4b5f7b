"""The report build: execute every notebook headless, convert to HTML, and index the results.

``robotnik-pin report [--out DIR] [--quick]``:

1. executes each notebook of ``notebooks/`` with nbclient in a fresh kernel (over IPC sockets, not
   TCP), in a staging folder beside ``DIR`` (the notebooks write their CSV, PNG, animation and
   summary files there; a staging folder left by a killed build is removed by the next one);
2. converts each executed notebook to one HTML page (nbconvert's ``lab`` template, figures
   embedded) that references nothing outside the report: no require.js, MathJax, mermaid or
   widget script from a CDN (the notebooks need none of them), so every page opens offline;
3. writes ``index.html`` linking every page, table and animation, with a one-line summary per case;
4. only then moves every file it wrote into ``DIR``, each with an atomic ``os.replace``. Files of
   ``DIR`` that the build does not write (e.g. ``reports/README.md``) are left alone.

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
from collections.abc import Sequence
from importlib import resources
from pathlib import Path

from robotnik_pin.exceptions import RobotnikError
from robotnik_pin.util.io import atomic_write_text
from robotnik_pin.views.reporting import FILE_LABELS
from robotnik_pin.views.timing import DEFINITION

__all__ = ["KEPT", "NOTEBOOKS", "ReportError", "build_report", "notebook_paths"]

_ANSI = re.compile(r"\x1b\[[0-9;]*m")

_SOCKETS = "robotnik-kernel-"  # prefix of the kernels' socket folders in the temporary directory

#: Files of the output folder that the build never writes, e.g. ``reports/README.md`` in a clone.
KEPT = frozenset({"README.md"})

#: The report's notebooks, in the order of the index.
NOTEBOOKS = ("robot", "case_A", "case_B", "case_C", "case_D", "wheel_driven", "terrain",
             "slip", "dynamics", "sweep", "paper_formulation")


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
    from nbclient.exceptions import CellExecutionError, DeadKernelError
    from traitlets.config import Config

    nb = nbformat.read(path, as_version=4)
    env_backup = {k: os.environ.get(k) for k in ("ROBOTNIK_REPORT_DIR", "ROBOTNIK_REPORT_QUICK")}
    os.environ["ROBOTNIK_REPORT_DIR"] = str(workdir)
    os.environ["ROBOTNIK_REPORT_QUICK"] = "1" if quick else "0"
    # IPC (Unix sockets in a private folder) instead of TCP on localhost: nothing listens on a
    # port, and ipykernel has no reason for its "running over TCP without encryption" warning.
    # The client owns (starts and shuts down) the kernel manager it makes from this config.
    sockets = tempfile.mkdtemp(prefix=f"{_SOCKETS}{os.getpid()}-")
    config = Config({"KernelManager": {"transport": "ipc", "ip": os.path.join(sockets, "k")}})
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3", config=config,
                            resources={"metadata": {"path": str(workdir)}})
    # The kernel process's own stderr (not the cells' output, which comes over IOPub) goes to a
    # log beside its sockets: libzmq's occasional shutdown noise ("Assertion failed: pfd.revents
    # & POLLIN") stays off the user's terminal, and a kernel that dies is reported with its log.
    log_path = Path(sockets) / "kernel-stderr.log"
    log = open(log_path, "wb")  # closed in the finally clause
    try:
        client.execute(stderr=log)
    except DeadKernelError as exc:
        log.flush()
        tail = log_path.read_text(errors="replace").strip().splitlines()[-5:]
        raise ReportError(f"the kernel died ({exc}); its last words: {' | '.join(tail) or '—'}",
                          notebook=path.stem) from exc
    except CellExecutionError as exc:
        cell = next((i + 1 for i, c in enumerate(nb.cells) if c.get("cell_type") == "code"
                     and any(o.get("output_type") == "error" for o in c.get("outputs", []))),
                    None)
        last = _ANSI.sub("", str(exc)).strip().splitlines()
        source = nb.cells[cell - 1].source.strip().splitlines()[0] if cell else ""
        raise ReportError(f"{last[-1] if last else repr(exc)} (in `{source}`)",
                          notebook=path.stem, cell=cell) from exc
    finally:
        log.close()
        shutil.rmtree(sockets, ignore_errors=True)
        for k, v in env_backup.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


#: nbconvert's ``lab`` page without the blocks that load scripts from a CDN: require.js,
#: MathJax, mermaid and the widget manager (the notebooks use neither math, diagrams nor
#: widgets), so that a page references nothing outside the report.
_OFFLINE_TEMPLATE = """{%- extends 'index.html.j2' -%}
{%- block html_head_js -%}{%- endblock html_head_js -%}
{%- block jupyter_widgets -%}{%- endblock jupyter_widgets -%}
{%- block html_head_js_mathjax -%}{%- endblock html_head_js_mathjax -%}
{%- block html_head_js_mermaidjs -%}{%- endblock html_head_js_mermaidjs -%}
"""


def _to_html(nb, title: str) -> str:
    from jinja2 import DictLoader
    from nbconvert import HTMLExporter

    exporter = HTMLExporter(template_name="lab", template_file="robotnik_offline.html.j2",
                            extra_loaders=[DictLoader({"robotnik_offline.html.j2":
                                                       _OFFLINE_TEMPLATE})])
    exporter.exclude_input_prompt = True
    exporter.exclude_output_prompt = True
    body, _ = exporter.from_notebook_node(nb, resources={"metadata": {"name": title}})
    return body


_PAGE_TITLES = {"robot": "The robot", "case_A": "Case A", "case_B": "Case B", "case_C": "Case C",
                "case_D": "Case D", "wheel_driven": "The wheel-driven mode",
                "terrain": "The terrain and the sprung rockers",
                "slip": "The skid-steer slip: calibration, odometry, path following",
                "dynamics": "The forces: motors, loads, springs and the lean of a skid turn",
                "sweep": "The sweeps: spring stiffness × bump height on case E",
                "paper_formulation": "The paper's formulation"}


def _index(pages: list[str], summaries: list[dict], files: list[str], quick: bool) -> str:
    rows = []
    linked = {f"{s['name']}.html" for s in summaries}
    runs = sorted({int(s.get("timing_runs", 0)) for s in summaries}) or [0]
    for s in summaries:
        links = " · ".join(f'<a href="{html.escape(f)}">{html.escape(FILE_LABELS.get(role, role))}</a>'
                           for role, f in s["files"].items() if role != "summary")
        linked.update(f for role, f in s["files"].items() if role != "summary")
        name = s["name"]
        pose = "".join(f"<td class=n>{s['final_pose'][c]:.3f}</td>"
                       for c in ("x", "y", "z", "phi"))
        rows.append(
            f'<tr><td><a href="{html.escape(name)}.html">'
            f"{html.escape(_PAGE_TITLES.get(name, name))}</a><br>"
            f"<small>{html.escape(re.sub(r'^Case [A-Z]: ', '', s['title']))}</small></td>"
            f"<td>{html.escape(s['mode'])}</td><td class=n>{s['duration']:.2f}</td>"
            f"<td class=n>{int(s['configurations']):d}</td>{pose}"
            f"<td class=n>{s['max_residual']:.1e}</td><td class=n>{s['mean_iterations']:.2f}</td>"
            f"<td class=n>{s['us_per_configuration']:.0f}</td><td>{links}</td></tr>")
    page_links = "\n".join(
        f'<li><a href="{html.escape(p)}">{html.escape(_PAGE_TITLES.get(p[:-5], p[:-5]))}</a></li>'
        for p in pages)
    other = "\n".join(f'<li><a href="{html.escape(f)}">{html.escape(f)}</a></li>'
                      for f in files if f not in linked)
    mode = " (quick: short durations)" if quick else ""
    definition = DEFINITION.format(runs=" or ".join(str(r) for r in runs))
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>robotnik_pin reports</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:80em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:.3em .6em;text-align:left;vertical-align:top}}
th{{background:#eee}}td.n{{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}}
.note{{color:#444;font-size:.9em;max-width:60em}}</style>
</head><body>
<h1>robotnik_pin — reports{html.escape(mode)}</h1>
<p>Built {html.escape(time.strftime('%Y-%m-%d %H:%M:%S'))}.
Each page is an executed notebook; the figures are the PNG files the CLI writes.</p>
<h2>Cases</h2>
<table><tr><th rowspan=2>case</th><th rowspan=2>driving mode(s)</th>
<th rowspan=2>duration [s]</th><th rowspan=2>configurations</th>
<th colspan=4>final pose of rod 1 (chassis CM)</th><th rowspan=2>max ‖Φ‖∞ [m, rad]</th>
<th rowspan=2>mean Newton iterations</th><th rowspan=2>µs per configuration</th>
<th rowspan=2>files</th></tr>
<tr><th>x [m]</th><th>y [m]</th><th>z [m]</th><th>φ [rad]</th></tr>
{chr(10).join(rows)}
</table>
<p class="note">{html.escape(definition)}</p>
<h2>Pages</h2>
<ul>
{page_links}
</ul>
<h2>Other files</h2>
<ul>
{other}
</ul>
</body></html>
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # somebody else's process
        return True
    return True


def _remove_stale(folder: Path, prefix: str) -> list[Path]:
    """Remove the folders ``<prefix><pid>-<random>`` of ``folder`` whose process is gone.

    Such folders are a build's staging folder (beside the output folder) and its kernels'
    socket folders (in the temporary directory); a build killed mid-way leaves them. One whose
    pid is alive belongs to a build still running and is left alone.
    """
    removed = []
    pattern = re.compile(rf"{re.escape(prefix)}(\d+)-[^/]+")
    for p in folder.glob(f"{prefix}*"):
        m = pattern.fullmatch(p.name)
        if p.is_dir() and m and not _alive(int(m.group(1))):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def build_report(
    out: str | Path = "reports",
    *,
    quick: bool = False,
    notebooks: Sequence[Path] | None = None,
    progress: bool | None = None,
    timeout: int = 1800,
) -> Path:
    """Execute the notebooks and write the report into ``out``; returns ``out/index.html``.

    Args:
        out: Output directory (created). Files in it that the build does not write are kept.
        quick: Short durations (CI).
        notebooks: Notebook files; default :func:`notebook_paths`.
        progress: A progress bar over the notebooks on stderr (tqdm); ``None``: only when
            stderr is a terminal.
        timeout: Per-cell timeout (s).

    Raises:
        ReportError: a notebook failed (its name, cell and error); ``out`` is left untouched.
    """
    from tqdm import tqdm

    show = sys.stderr.isatty() if progress is None else bool(progress)
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    paths = list(notebooks) if notebooks is not None else notebook_paths()
    for p in paths:
        if not p.is_file():
            raise ReportError("notebook file not found", notebook=str(p))
    _remove_stale(out.parent, f".{out.name}-staging-")
    _remove_stale(Path(tempfile.gettempdir()), _SOCKETS)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}-staging-{os.getpid()}-",
                                    dir=out.parent))
    try:
        pages = []
        with tqdm(paths, desc="report", unit="notebook", file=sys.stderr, disable=not show,
                  dynamic_ncols=True) as bar:
            for path in bar:
                bar.set_postfix_str(path.name)
                nb = _execute(path, staging, quick, timeout)
                page = f"{path.stem}.html"
                (staging / page).write_text(_to_html(nb, path.stem))
                pages.append(page)
        summaries = [json.loads(p.read_text()) for p in sorted(staging.glob("*.summary.json"))]
        files = sorted(p.name for p in staging.iterdir() if p.is_file()
                       and p.name not in pages and not p.name.endswith(".summary.json"))
        atomic_write_text(staging / "index.html", _index(pages, summaries, files, quick))
        out.mkdir(parents=True, exist_ok=True)
        for p in sorted(staging.iterdir()):
            if p.is_file() and p.name not in KEPT:
                os.replace(p, out / p.name)
        return out / "index.html"
    finally:
        shutil.rmtree(staging, ignore_errors=True)
