"""What a figure shows, read back from the matplotlib objects rather than from the PNG's size.

`capture_saved_figures(monkeypatch)` records every Figure saved while it is in force (file name ->
Figure), so a test can look at the axes, lines, labels and legends the plotting code drew; the
PNGs are still written as usual. Works for pyplot figures and for bare `Figure` objects alike.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


def capture_saved_figures(monkeypatch) -> dict:
    figure = pytest.importorskip("matplotlib.figure")
    saved: dict = {}
    original = figure.Figure.savefig

    def savefig(self, fname, *args, **kwargs):
        saved[Path(fname).name] = self
        return original(self, fname, *args, **kwargs)
    monkeypatch.setattr(figure.Figure, "savefig", savefig)
    return saved


def lines(ax) -> dict:
    """The axes' labelled lines by label (unlabelled ones, e.g. axhline/axvline, left out)."""
    found = {}
    for line in ax.get_lines():
        label = line.get_label()
        if not label.startswith("_"):
            assert label not in found, f"two lines labelled {label!r}"
            found[label] = line
    return found


def xy(line) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(line.get_xdata(), dtype=float), np.asarray(line.get_ydata(), dtype=float)


def assert_line(line, x, y) -> None:
    """The line's data are exactly `x`, `y` (NaN where they have NaN)."""
    got_x, got_y = xy(line)
    np.testing.assert_array_equal(got_x, np.asarray(x, dtype=float), err_msg=f"x of {line.get_label()!r}")
    np.testing.assert_array_equal(got_y, np.asarray(y, dtype=float), err_msg=f"y of {line.get_label()!r}")


def assert_line_3d(line, x, y, z) -> None:
    got = [np.asarray(v, dtype=float) for v in line.get_data_3d()]
    for axis, g, want in zip("xyz", got, (x, y, z)):
        np.testing.assert_array_equal(g, np.asarray(want, dtype=float), err_msg=f"{axis} of {line.get_label()!r}")


def legend_labels(ax) -> list[str]:
    legend = ax.get_legend()
    assert legend is not None, f"no legend on {ax.get_title()!r}"
    return [text.get_text() for text in legend.get_texts()]


def vertical_lines_x(ax) -> list[float]:
    """x of every unlabelled vertical line (axvline) on the axes, in drawing order."""
    out = []
    for line in ax.get_lines():
        x, y = xy(line)
        if line.get_label().startswith("_") and len(x) == 2 and x[0] == x[1] and tuple(y) == (0.0, 1.0):
            out.append(float(x[0]))
    return out


def horizontal_lines_y(ax) -> list[float]:
    """y of every horizontal line (axhline) on the axes, in drawing order."""
    out = []
    for line in ax.get_lines():
        x, y = xy(line)
        if len(y) == 2 and y[0] == y[1] and tuple(x) == (0.0, 1.0):
            out.append(float(y[0]))
    return out


def annotations(ax) -> dict[str, tuple]:
    """Annotation text -> the point it is attached to."""
    return {a.get_text(): tuple(float(v) for v in a.xy) for a in ax.texts if hasattr(a, "xy")}
