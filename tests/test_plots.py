"""The path figure (plots.path_figure): legend, visible requested path, start and direction,
section numbering and labels, cropping. Truth: the scenario file itself (parsed here with tomllib),
the trajectory's table, and matplotlib's own artists.
"""

from __future__ import annotations

import re
import tomllib

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.lines import Line2D
from matplotlib.text import Annotation

from robotnik_pin.core.trajectory import simulate
from robotnik_pin.motion.scenario import example_scenarios, plan_view
from robotnik_pin.paper.cases import case_motion
from robotnik_pin.views.plots import path_figure, save_figure, section_labels

# The driving modes of case D's nine sections, as the comments of data/scenarios/case-d.toml and
# the paper's Fig. 15 state them.
CASE_D_MODES = ["a.1.2.1", "a.1.2.2", "a.2.1", "a.2.2", "a.2.2", "a.2.3", "a.2.2", "a.1.3.1",
                "a.1.3.3"]
START_LABEL = "start (arrow: direction of travel)"
REQUESTED = "requested path of G"


@pytest.fixture(scope="module")
def case_d(robot):
    spec = case_motion("D", robot.params)
    traj = simulate(robot, spec.motion, spec.times(0.05), name="case_D")
    return spec, traj


@pytest.fixture(scope="module")
def figure_d(case_d):
    spec, traj = case_d
    fig = path_figure(traj, plan_view(spec.motion))
    fig.canvas.draw()
    yield fig
    plt.close(fig)


def _lines(fig) -> dict[str, Line2D]:
    (ax,) = fig.axes
    return {ln.get_label(): ln for ln in ax.get_lines()}


def test_every_line_has_a_legend_entry(figure_d):
    (ax,) = figure_d.axes
    lines = ax.get_lines()
    labels = [ln.get_label() for ln in lines]
    assert all(not lab.startswith("_") for lab in labels), labels
    assert len(set(labels)) == len(labels)
    (legend,) = figure_d.legends
    assert sorted(t.get_text() for t in legend.get_texts()) == sorted(labels)


def test_sections_are_numbered_from_one_with_kind_and_mode(figure_d, case_d):
    spec, traj = case_d
    toml = tomllib.loads(example_scenarios()["case-d"].read_text())
    kinds = [sec["kind"] for sec in toml["section"]]
    expected = [f"{i + 1} {kind} {mode}"
                for i, (kind, mode) in enumerate(zip(kinds, CASE_D_MODES, strict=True))]
    (legend,) = figure_d.legends
    texts = [t.get_text() for t in legend.get_texts()]
    assert [t for t in texts if re.match(r"\d+ ", t)] == expected
    assert list(section_labels(traj, plan_view(spec.motion)).values()) == expected
    # On the plot: the numbers 1..9, each next to the middle of its section's track.
    (ax,) = figure_d.axes
    numbers = {a.get_text(): a for a in ax.texts if isinstance(a, Annotation) and a.get_text()}
    assert sorted(numbers, key=int) == [str(i) for i in range(1, 10)]
    x, y = traj.column("x_1"), traj.column("y_1")
    for k in range(9):
        mask = traj.sections == k
        pts = np.column_stack([x[mask], y[mask]])
        anchor = np.array(numbers[str(k + 1)].xy)  # the point the number is attached to
        assert np.min(np.linalg.norm(pts - anchor, axis=1)) <= 1e-9
        label_at = np.array(numbers[str(k + 1)].xyann)
        assert 0.05 < np.linalg.norm(label_at - anchor) < 1.0  # beside the track (m)


def test_requested_path_is_drawn_on_top_and_dashed(figure_d, case_d):
    _, traj = case_d
    lines = _lines(figure_d)
    req = lines[REQUESTED]
    sections = [ln for lab, ln in lines.items() if re.match(r"\d+ ", lab)]
    assert len(sections) == 9
    assert req.get_zorder() > max(ln.get_zorder() for ln in sections)
    assert req.get_linestyle() not in ("-", "solid", "None")
    xy = req.get_xydata()
    # It starts where the chassis CM starts (G = rod 1's ground track on flat ground).
    np.testing.assert_allclose(xy[0], traj.table[0, 0, 0, :2], atol=2e-3)


def test_start_and_direction_are_marked(figure_d, case_d):
    _, traj = case_d
    lines = _lines(figure_d)
    np.testing.assert_allclose(lines[START_LABEL].get_xydata()[0], traj.table[0, 0, 0, :2])
    np.testing.assert_allclose(lines["end"].get_xydata()[0], traj.table[-1, 0, 0, :2])
    (ax,) = figure_d.axes
    arrows = [a for a in ax.texts if isinstance(a, Annotation) and not a.get_text()
              and np.allclose(a.xyann, traj.table[0, 0, 0, :2])]
    assert len(arrows) == 1
    d = np.array(arrows[0].xy) - np.array(arrows[0].xyann)
    # Case D starts from rest along +X: the position 2 s later lies ahead.
    later = traj.table[round(2.0 / traj.dt), 0, 0, :2] - traj.table[0, 0, 0, :2]
    cos = d @ later / np.linalg.norm(d) / np.linalg.norm(later)
    assert cos > 0.999


def test_limits_are_cropped_to_the_data(figure_d, case_d):
    spec, traj = case_d
    data = [traj.table[:, 0, i - 1, :2] for i in (1, 10, 12)] + [plan_view(spec.motion).xy]
    pts = np.concatenate(data)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    allowed = 0.05 * float(np.max(hi - lo)) + 0.1  # m
    (ax,) = figure_d.axes
    for (a, b), lo_k, hi_k in zip((ax.get_xlim(), ax.get_ylim()), lo, hi, strict=True):
        assert 0.0 < lo_k - a <= allowed
        assert 0.0 < b - hi_k <= allowed
    assert ax.get_aspect() == 1.0  # equal scales
    # The axes fill the figure's width, or its height when the path is tall.
    box = ax.get_position()
    assert max(box.width, box.height) >= 0.8


@pytest.mark.parametrize("name", ["figure-eight", "s-curve", "braking-stop"])
def test_example_scenarios_draw_and_save(robot, name, tmp_path):
    from robotnik_pin.motion.scenario import load_scenario

    sc = load_scenario(example_scenarios()[name])
    traj = simulate(robot, sc.motion(robot.params), sc.times()[::5], name=name)
    fig = path_figure(traj, sc.plan_view())
    kinds = [s.kind for s in sc.sections]
    labels = [ln.get_label() for ln in fig.axes[0].get_lines()]
    numbered = [lab for lab in labels if re.match(r"\d+ ", lab)]
    assert [lab.split()[:2] for lab in numbered] == [[str(i + 1), k] for i, k in enumerate(kinds)]
    out = save_figure(fig, tmp_path / f"{name}_path.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_array_path_labels_without_kind(robot):
    spec = case_motion("A", robot.params)
    traj = simulate(robot, spec.motion, spec.times(0.1), name="case_A")
    xy = plan_view(spec.motion).xy
    fig = path_figure(traj, xy)
    labels = [ln.get_label() for ln in fig.axes[0].get_lines()]
    assert "1 a.1.2.2" in labels and REQUESTED in labels
    np.testing.assert_array_equal(_lines(fig)[REQUESTED].get_xydata(), xy)
    plt.close(fig)
    fig = path_figure(traj)
    labels = [ln.get_label() for ln in fig.axes[0].get_lines()]
    assert REQUESTED not in labels and "1 a.1.2.2" in labels
    plt.close(fig)
