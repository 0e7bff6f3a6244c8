"""The marker sheet to print: the four corner markers and every robot's, at their true size.

A PDF (matplotlib, at the size given in millimetres: print it at 100 %, no "fit to page")
or a PNG of the same page at 300 dots per inch. Each marker is labelled with what it is
for, a robot's with an arrow to its front (the marker's top edge goes toward the robot's
front). A ChArUco board for `chaincatch camera calibrate` can be written the same way.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from chaincatch.camera.detect import CORNER_IDS
from chaincatch.camera.lens import Board
from chaincatch.errors import ConfigError

if TYPE_CHECKING:  # matplotlib is imported only when a sheet is drawn
    from matplotlib.axes import Axes

A4_MM = (210.0, 297.0)
MM_PER_INCH = 25.4
PNG_DPI = 300
GAP_MM = 12.0  # between two markers, for the labels and the scissors


def labels(width: int, height: int, markers: Mapping[str, int]) -> list[tuple[int, str]]:
    """Every marker of the sheet with its label: the corners first, then the robots."""
    corners = ((0, 0), (width, 0), (width, height), (0, height))
    out = [(i, f"corner {i} at {c}") for i, c in zip(CORNER_IDS, corners, strict=True)]
    return out + [(marker, f"{name} (id {marker}) front ^") for name, marker in markers.items()]


def write_sheet(
    path: str | Path, dictionary: int, entries: list[tuple[int, str]], side_mm: float
) -> int:
    """The sheet(s) of `entries` at `path` (.pdf or .png; pages after the first get -2,
    -3... in their name); the number of pages."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".pdf", ".png"):
        raise ConfigError(f"--out {path}: give a .pdf or a .png file")
    across, down = page_grid(side_mm)
    per_page = across * down
    pages = math.ceil(len(entries) / per_page)
    aruco = cv2.aruco.getPredefinedDictionary(dictionary)
    for page in range(pages):
        from matplotlib.figure import Figure  # here: `chaincatch --help` imports this module

        figure = Figure(figsize=(A4_MM[0] / MM_PER_INCH, A4_MM[1] / MM_PER_INCH))
        for slot, (marker, label) in enumerate(entries[page * per_page : (page + 1) * per_page]):
            axes = figure.add_axes(marker_box(slot, across, side_mm))
            draw_marker(axes, cv2.aruco.generateImageMarker(aruco, marker, 240), label)
        target = path if page == 0 else path.with_name(f"{path.stem}-{page + 1}{path.suffix}")
        figure.savefig(target, dpi=PNG_DPI if suffix == ".png" else 72)
    return pages


def page_grid(side_mm: float) -> tuple[int, int]:
    """How many markers of `side_mm` an A4 page holds across and down; ConfigError if
    a marker does not fit."""
    cell = side_mm + GAP_MM
    across = max(int((A4_MM[0] - 10) // cell), 1)
    down = max(int((A4_MM[1] - 10) // cell), 1)
    if across * down == 0 or side_mm > A4_MM[0] - 20:
        raise ConfigError(f"--size {side_mm:g} mm: a marker must fit an A4 page")
    return across, down


def marker_box(slot: int, across: int, side_mm: float) -> tuple[float, float, float, float]:
    """Where the marker in `slot` (row by row) sits on the page, as matplotlib's
    (left, bottom, width, height) fractions of it."""
    cell = side_mm + GAP_MM
    col, row = slot % across, slot // across
    left = 5 + col * cell + GAP_MM / 2
    top = 5 + row * cell + GAP_MM / 2
    return (
        left / A4_MM[0],
        1 - (top + side_mm) / A4_MM[1],
        side_mm / A4_MM[0],
        side_mm / A4_MM[1],
    )


def draw_marker(axes: Axes, image: cv2.typing.MatLike, label: str) -> None:
    """One marker's image, pixel for pixel, with its label above it."""
    axes.imshow(image, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
    axes.set_axis_off()
    axes.set_title(label, fontsize=7, pad=2)


def write_board(path: str | Path, board: Board) -> None:
    """The ChArUco board as a PNG (or PDF) to print and photograph."""
    path = Path(path)
    image = board.image()
    if path.suffix.lower() == ".png":
        if not cv2.imwrite(str(path), image):
            raise ConfigError(f"--out {path}: cannot write it")
        return
    from matplotlib.figure import Figure

    figure = Figure(figsize=(A4_MM[1] / MM_PER_INCH, A4_MM[0] / MM_PER_INCH))
    axes = figure.add_axes((0.05, 0.05, 0.9, 0.9))
    axes.imshow(np.asarray(image), cmap="gray", vmin=0, vmax=255, interpolation="nearest")
    axes.set_axis_off()
    figure.savefig(path)
