"""What a reader of a figure would trip over, measured from matplotlib's own text extents.

>>> problems = check_figure(fig)          # doctest: +SKIP
>>> [str(p) for p in problems]            # doctest: +SKIP
['overlap: x tick label "0.25" and legend of panel 1']

Three kinds of problem, each found from the bounding boxes the renderer gives every text:

``overlap``
    Two texts drawn over each other (tick labels, axis labels, titles, annotations, legend
    entries), or a text under a legend that is not its own.
``clipped``
    A text the axes clip (``clip_on``) that reaches outside them: part of it is not drawn.
``unlabelled``
    An axis whose tick labels are shown but that has no label (its quantity and unit).
``covers data``
    A legend inside the axes drawn over a data point of a line or a marker.
``notation``
    A text that spells a state or an operator in ASCII (``theta1``, ``+-``) where the one notation
    (:mod:`twomass.core.symbols`) has a symbol.

The report's notebooks check every figure they show (:meth:`twomass.lab.notebook.Workspace.save`)
and the test suite fails on any problem.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FigureProblem", "check_figure"]

#: Pixels two boxes may share before they count as overlapping (anti-aliasing, glyph padding).
TOLERANCE_PX = 1.5


@dataclass(frozen=True)
class FigureProblem:
    """One thing wrong with a figure.

    Attributes
    ----------
    kind : str
        ``"overlap"``, ``"clipped"`` or ``"unlabelled"``.
    what : str
        The texts or the axis concerned, in words.
    """

    kind: str
    what: str

    def __str__(self) -> str:
        return f"{self.kind}: {self.what}"


@dataclass(frozen=True)
class _Box:
    """A drawn text (or a legend's frame) and where it is on the canvas (pixels)."""

    name: str
    bbox: object
    group: object  # texts of one legend share a group: they may touch their own frame
    text: str = ""


def check_figure(fig) -> list[FigureProblem]:
    """Every problem of ``fig`` (a drawn or undrawn matplotlib Figure); empty when none.

    The figure is drawn once (without output) so that every extent is the one a saved PNG has.
    """
    fig.draw_without_rendering()
    renderer = fig.canvas.get_renderer()
    boxes, legends, problems = [], [], []
    panels = _panels(fig)
    for i, ax in enumerate(panels, start=1):
        where = f"panel {i}" if len(panels) > 1 else "the axes"
        boxes += _axes_texts(ax, where, renderer)
        legends += _legend_boxes(ax, where, renderer)
        problems += _clipped(ax, where, renderer)
        problems += _unlabelled(ax, where)
        problems += _legend_over_data(ax, where, renderer)
    boxes += _figure_texts(fig, renderer)
    problems += _overlaps(boxes, legends)
    problems += _notation(boxes + [t for _, texts in legends for t in texts])
    return problems


def _panels(fig) -> list:
    return [ax for ax in fig.get_axes() if ax.get_visible() and ax.axison]


def _drawn(text) -> bool:
    return text.get_visible() and bool(text.get_text().strip()) and text.get_alpha() != 0


def _box(name, text, renderer, group=None) -> _Box:
    return _Box(name, text.get_window_extent(renderer), group, text.get_text())


def _notation(boxes: list[_Box]) -> list[FigureProblem]:
    from twomass.core.symbols import ASCII

    return [FigureProblem("notation", f"{b.name} spells {ASCII.search(b.text).group(0)!r}")
            for b in boxes if ASCII.search(b.text)]


def _axes_texts(ax, where, renderer) -> list[_Box]:
    """Titles, axis labels, offset texts, the tick labels drawn, and the axes' own texts."""
    named = [
        (f"title of {where}", ax.title),
        (f"left title of {where}", ax._left_title),
        (f"right title of {where}", ax._right_title),
        (f"x label of {where}", ax.xaxis.label),
        (f"y label of {where}", ax.yaxis.label),
        (f"x offset of {where}", ax.xaxis.get_offset_text()),
        (f"y offset of {where}", ax.yaxis.get_offset_text()),
    ]
    for axis, letter in ((ax.xaxis, "x"), (ax.yaxis, "y")):
        for tick in _ticks_drawn(axis):
            for label in (tick.label1, tick.label2):
                named.append((f'{letter} tick label "{label.get_text()}" of {where}', label))
    for text in ax.texts:
        named.append((f'text "{_short(text.get_text())}" in {where}', text))
    return [_box(name, t, renderer, group=ax) for name, t in named if _drawn(t)]


def _ticks_drawn(axis) -> list:
    """The ticks matplotlib draws (those inside the view), not every tick object it keeps."""
    return list(axis._update_ticks())


def _legend_boxes(ax, where, renderer) -> list[tuple[_Box, list[_Box]]]:
    """Each legend of the axes: its frame and its own texts."""
    found = []
    for legend in [ax.get_legend()] + [c for c in ax.artists if hasattr(c, "get_texts")]:
        if legend is None or not legend.get_visible():
            continue
        frame = _Box(f"legend of {where}", legend.get_window_extent(renderer), legend)
        texts = [legend.get_title()] + list(legend.get_texts())
        found.append((frame, [_box(f'legend entry "{_short(t.get_text())}"', t, renderer, legend) for t in texts if _drawn(t)]))
    return found


def _figure_texts(fig, renderer) -> list[_Box]:
    titles = {"_suptitle": "figure title", "_supxlabel": "figure x label", "_supylabel": "figure y label"}
    titled = {id(getattr(fig, attr, None)): name for attr, name in titles.items()}
    named = [(titled.get(id(t), f'figure text "{_short(t.get_text())}"'), t) for t in fig.texts]
    for attr, name in titles.items():
        text = getattr(fig, attr, None)
        if text is not None and text not in fig.texts:
            named.append((name, text))
    for legend in fig.legends:
        named += [(f'legend entry "{_short(t.get_text())}"', t) for t in legend.get_texts()]
    return [_box(name, t, renderer, group=fig) for name, t in named if _drawn(t)]


def _overlaps(boxes: list[_Box], legends) -> list[FigureProblem]:
    """Pairs of texts that share more than the tolerance, and texts under a legend not theirs."""
    problems = []
    everything = boxes + [t for _, texts in legends for t in texts]
    for i, a in enumerate(everything):
        for b in everything[i + 1 :]:
            if _intersect(a.bbox, b.bbox):
                problems.append(FigureProblem("overlap", f"{a.name} and {b.name}"))
    for frame, own in legends:
        for b in everything:
            if b.group is not frame.group and b not in own and _intersect(frame.bbox, b.bbox):
                problems.append(FigureProblem("overlap", f"{b.name} under the {frame.name}"))
    return problems


def _intersect(a, b) -> bool:
    width = min(a.x1, b.x1) - max(a.x0, b.x0)
    height = min(a.y1, b.y1) - max(a.y0, b.y0)
    return width > TOLERANCE_PX and height > TOLERANCE_PX


def _clipped(ax, where, renderer) -> list[FigureProblem]:
    """The axes' own texts drawn with clipping on that reach outside the axes."""
    frame = ax.get_window_extent(renderer)
    problems = []
    for text in ax.texts:
        if not (_drawn(text) and text.get_clip_on()):
            continue
        box = text.get_window_extent(renderer)
        outside = box.x0 < frame.x0 - TOLERANCE_PX or box.x1 > frame.x1 + TOLERANCE_PX
        outside = outside or box.y0 < frame.y0 - TOLERANCE_PX or box.y1 > frame.y1 + TOLERANCE_PX
        if outside:
            problems.append(FigureProblem("clipped", f'text "{_short(text.get_text())}" in {where}'))
    return problems


def _unlabelled(ax, where) -> list[FigureProblem]:
    """An axis that shows tick labels needs a label; a colour bar's long axis too."""
    problems = []
    for axis, letter in ((ax.xaxis, "x"), (ax.yaxis, "y")):
        if not axis.get_visible():
            continue
        shown = [t for t in _ticks_drawn(axis) if _drawn(t.label1) or _drawn(t.label2)]
        if shown and not axis.label.get_text().strip():
            problems.append(FigureProblem("unlabelled", f"{letter} axis of {where}"))
    return problems


def _legend_over_data(ax, where, renderer) -> list[FigureProblem]:
    """A legend inside the axes with a data point of a line (of 3 points or more) or a marker under it."""
    import numpy as np

    legend = ax.get_legend()
    if legend is None or not legend.get_visible():
        return []
    frame = legend.get_window_extent(renderer)
    axes_box = ax.get_window_extent(renderer)
    if not _intersect(frame, axes_box):
        return []  # placed outside the axes
    from matplotlib.collections import PathCollection

    points = [line.get_transform().transform(line.get_xydata()) for line in ax.lines if _is_data(line)]
    points += [c.get_offset_transform().transform(c.get_offsets()) for c in ax.collections
               if isinstance(c, PathCollection) and c.get_visible()]
    for xy in points:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        inside = (xy[:, 0] > frame.x0) & (xy[:, 0] < frame.x1) & (xy[:, 1] > frame.y0) & (xy[:, 1] < frame.y1)
        if inside.any():
            return [FigureProblem("covers data", f"the legend of {where}")]
    return []


def _is_data(line) -> bool:
    """A line of data: visible, with markers or at least 3 points (not a reference line)."""
    marked = line.get_marker() not in ("", " ", "None", None)
    return line.get_visible() and (marked or len(line.get_xydata()) >= 3)


def _short(text: str, n: int = 30) -> str:
    text = " ".join(text.split())
    return text if len(text) <= n else text[: n - 1] + "…"
