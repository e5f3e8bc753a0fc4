"""Where things go on a picture: fonts, views, titles, legend, colour bar and name labels.

:class:`Sheet` lays a picture out (all in full-size pixels, floats): from the top the
figure title, the views' titles, the views side by side at one common scale, then the
legend; a colour bar, when there is one, on the right of the views. It decides sizes and
positions only; :mod:`skelframe.tools.render` draws.

Text is set with FreeType in DejaVu Sans, read from matplotlib's data folder without
importing matplotlib, else from the system, else Pillow's default font. Nothing is ever
clipped: a title that does not fit gets smaller, then wrapped; a view's title goes on one,
two or three lines, or smaller; colour-bar labels get the room they measure; joint names
that would collide are moved around their joint or left out (:func:`place_labels`).
"""
from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np

__all__ = ["Sheet", "Panel", "font", "text_width", "line_height", "wrap", "nice_ticks",
           "tick_labels", "place_labels"]


# ---------------------------------------------------------------------------------------
# fonts and text
# ---------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _font_file() -> str | None:
    """DejaVu Sans from matplotlib's data folder (found, not imported) or the system."""
    import importlib.util

    places = []
    try:
        spec = importlib.util.find_spec("matplotlib")
    except (ImportError, ValueError):
        spec = None
    for d in (spec.submodule_search_locations or []) if spec is not None else []:
        places.append(Path(d) / "mpl-data" / "fonts" / "ttf" / "DejaVuSans.ttf")
    places += [Path("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"),
               Path("/usr/share/fonts/TTF/DejaVuSans.ttf"),
               Path("/usr/share/fonts/dejavu/DejaVuSans.ttf"),
               Path("/Library/Fonts/DejaVuSans.ttf")]
    for p in places:
        if p.is_file():
            return str(p)
    return None


@functools.lru_cache(maxsize=64)
def font(px: float):
    """A font whose em is ``px`` pixels: DejaVu Sans, else Pillow's default font."""
    from PIL import ImageFont

    path = _font_file()
    if path is not None:
        try:
            return ImageFont.truetype(path, px)
        except OSError:
            pass
    try:
        return ImageFont.load_default(size=px)
    except TypeError:  # Pillow < 10.1: a fixed bitmap font
        return ImageFont.load_default()


def text_width(fnt, text: str) -> float:
    """Advance width in pixels of the widest line of ``text``."""
    return float(max((fnt.getlength(line) for line in text.split("\n")), default=0.0))


def line_height(fnt) -> float:
    """Ascent plus descent: the distance between two lines of text."""
    try:
        ascent, descent = fnt.getmetrics()
        return float(ascent + descent)
    except AttributeError:
        return float(fnt.getbbox("Hg")[3])


def wrap(fnt, text: str, width: float) -> str:
    """``text`` broken into lines no wider than ``width``: at spaces, else inside words."""
    lines: list[str] = []
    for para in text.split("\n"):
        line = ""
        for word in para.split(" "):
            trial = f"{line} {word}" if line else word
            if fnt.getlength(trial) <= width or not trial.strip():
                line = trial
                continue
            if line:
                lines.append(line)
            line = ""
            for ch in word:         # a word wider than the line: break it anywhere
                if line and fnt.getlength(line + ch) > width:
                    lines.append(line)
                    line = ""
                line += ch
        lines.append(line)
    return "\n".join(lines)


def _ellipsize(fnt, text: str, width: float) -> str:
    """``text``, cut at the end with an ellipsis so that it is no wider than ``width``."""
    if fnt.getlength(text) <= width:
        return text
    while text and fnt.getlength(text + "…") > width:
        text = text[:-1]
    return text + "…" if text else ""


def describe(frame: np.ndarray) -> str:
    """``camera +Z, up +Y`` when the frame (rows right, up, forward) is axis-aligned."""
    def ax(d):
        k = int(np.argmax(np.abs(d)))
        if abs(d[k]) > 0.999:
            return ("+" if d[k] > 0 else "-") + "XYZ"[k]
        return "(" + ", ".join(f"{x:.2f}" for x in d) + ")"
    return f"camera {ax(-frame[2])}, up {ax(frame[1])}"


# ---------------------------------------------------------------------------------------
# colour-bar ticks
# ---------------------------------------------------------------------------------------
def nice_ticks(lo: float, hi: float, most: int) -> tuple[np.ndarray, float]:
    """Round values in ``[lo, hi]``: multiples of 1, 2, 2.5 or 5 times a power of ten.

    Parameters
    ----------
    lo, hi : float
        ``lo < hi``.
    most : int
        At most this many ticks (at least 2 are returned).

    Returns
    -------
    ticks : (t,) float64
        Increasing, ``t >= 2``; ``lo`` and ``hi`` themselves when no round step gives two.
    step : float
        Their spacing (``hi - lo`` for the fallback).
    """
    span = hi - lo
    most = max(2, int(most))
    if not span > 0 or not math.isfinite(span):
        return np.array([lo, hi]), max(span, 0.0)
    mag = 10.0 ** math.floor(math.log10(span / most))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0, 20.0):
        step = m * mag
        # integer multiples of the step (no accumulated rounding), a hair of slack at the ends
        first, last = math.ceil(lo / step - 1e-9), math.floor(hi / step + 1e-9)
        if last - first + 1 <= most:
            break
    if last - first + 1 < 2:
        return np.array([lo, hi]), span
    return np.arange(first, last + 1) * step, step


def tick_labels(ticks: np.ndarray, step: float) -> list[str]:
    """Text of the ticks: as many decimals as the step needs; powers of ten when large or tiny."""
    big = float(np.max(np.abs(ticks))) if len(ticks) else 0.0
    if step > 0 and (big >= 1e6 or big < 1e-4 or step < 1e-5):
        return [f"{t:.3g}" for t in ticks]
    decimals = 0
    while step > 0 and decimals < 10 and abs(round(step, decimals) - step) > 1e-9 * step:
        decimals += 1
    # + 0.0 turns -0.0 into 0.0: no "-0" label
    return [f"{round(float(t), decimals) + 0.0:.{decimals}f}" for t in ticks]


# ---------------------------------------------------------------------------------------
# name labels
# ---------------------------------------------------------------------------------------
def place_labels(points: np.ndarray, sizes: np.ndarray, radius: float, gap: float,
                 bounds, order=None) -> list[tuple[float, float] | None]:
    """Greedy placement of one text box per point, none over another.

    Each point, in ``order``, tries positions around it: right of it and a little above
    (the usual place), right and below, left and above, left and below, right, left, above,
    below. It takes the first one that stays inside ``bounds``, overlaps no label already
    placed and covers no other point's dot; failing that, the first one that overlaps no
    label (a dot may be covered); failing that, the point gets no label. The first points
    in ``order`` thus keep their usual place.

    Parameters
    ----------
    points : (n, 2) float
        Where the labelled dots are, in pixels (y down).
    sizes : (n, 2) float
        Width and height of each label's box.
    radius : float
        A dot's radius: a label keeps ``radius + gap`` from its own point.
    gap : float
        Space kept between a label and its dot, and between two labels.
    bounds : (x0, y0, x1, y1)
        Labels stay inside.
    order : sequence of int, optional
        The points by priority (default: as given).

    Returns
    -------
    list of (float, float) or None
        Per point (in the input's order), the top-left corner of its box, or None.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
    n = len(points)
    out: list[tuple[float, float] | None] = [None] * n
    if n == 0:
        return out
    bx0, by0, bx1, by1 = (float(b) for b in bounds)
    d = radius + gap
    placed = np.empty((0, 4))
    dots = np.concatenate([points - radius, points + radius], axis=1)   # (n, 4) squares
    for i in (range(n) if order is None else order):
        x, y = points[i]
        w, h = sizes[i]
        cands = [(x + d, y - 0.35 * d - h), (x + d, y + 0.35 * d), (x - d - w, y - 0.35 * d - h),
                 (x - d - w, y + 0.35 * d), (x + d + gap, y - h / 2), (x - d - gap - w, y - h / 2),
                 (x - w / 2, y - d - h), (x - w / 2, y + d)]
        c = np.array(cands)
        box = np.concatenate([c, c + (w, h)], axis=1)                    # (8, 4)
        inside = ((box[:, 0] >= bx0) & (box[:, 1] >= by0) & (box[:, 2] <= bx1)
                  & (box[:, 3] <= by1))
        free = inside & ~_overlaps(box, placed, gap).any(axis=1)
        others = np.delete(dots, i, axis=0)
        clear = free & ~_overlaps(box, others, 0.0).any(axis=1)
        pick = np.flatnonzero(clear)
        if not len(pick):
            pick = np.flatnonzero(free)
        if len(pick):
            j = int(pick[0])
            out[i] = (float(c[j, 0]), float(c[j, 1]))
            placed = np.vstack([placed, box[j]])
    return out


def _overlaps(a: np.ndarray, b: np.ndarray, gap: float) -> np.ndarray:
    """(len(a), len(b)) bool: the boxes (x0, y0, x1, y1) come closer than ``gap``."""
    if not len(b):
        return np.zeros((len(a), 0), dtype=bool)
    return ((a[:, None, 0] < b[None, :, 2] + gap) & (b[None, :, 0] < a[:, None, 2] + gap)
            & (a[:, None, 1] < b[None, :, 3] + gap) & (b[None, :, 1] < a[:, None, 3] + gap))


# ---------------------------------------------------------------------------------------
# the layout
# ---------------------------------------------------------------------------------------
class Panel:
    """One view on the sheet: view coordinates to pixels (full-size picture, floats)."""

    def __init__(self, name, frame, left, top, xmin, ymax, width, height, scale):
        self.name, self.frame = name, frame
        self.left, self.top = left, top
        self.xmin, self.ymax = xmin, ymax
        self.width, self.height, self.scale = width, height, scale

    def project(self, p: np.ndarray) -> np.ndarray:
        """(k, 2) pixel positions of the (k, 3) points ``p``."""
        x = self.left + (p @ self.frame[0] - self.xmin) * self.scale
        y = self.top + (self.ymax - p @ self.frame[1]) * self.scale
        return np.stack([x, y], axis=1)

    def depth(self, p: np.ndarray) -> np.ndarray:
        """(k,) distance of the (k, 3) points ``p`` along the viewing direction (larger: farther)."""
        return p @ self.frame[2]


class ColourBar:
    """Layout of a vertical colour bar right of the views (full-size pixels).

    ``x`` and ``width`` place the bar; ``top`` and ``bottom`` are set by :class:`Sheet`
    once the views are placed. ``ticks`` (t,) are values in ``[lo, hi]``, ``labels`` their
    text in ``tick_font``, right of the bar; ``caption`` (possibly shortened) is written
    upwards in ``caption_font`` right of the labels.
    """

    def __init__(self, lo: float, hi: float, caption: str | None, k: float, px: float):
        self.lo, self.hi, self.k = lo, hi, k
        self.tick_font = font(px)
        self.caption_font = font(px * 1.08)
        self.bar_w = 15 * k
        self.tick_len = 4 * k
        self.pad = 3 * k
        self.caption_raw = caption or ""
        self.ticks, self.step = nice_ticks(lo, hi, 8)
        self.labels = tick_labels(self.ticks, self.step)
        self.label_w = max((text_width(self.tick_font, s) for s in self.labels), default=0.0)
        self.caption_h = line_height(self.caption_font) if caption else 0.0

    @property
    def total_width(self) -> float:
        """Room taken right of the views: gap, bar, ticks, labels, caption, margin."""
        extra = self.pad * 2 + self.caption_h if self.caption_h else 0.0
        return 14 * self.k + self.bar_w + self.tick_len + self.pad + self.label_w + extra + 4 * self.k

    def place(self, x: float, top: float, bottom: float) -> None:
        """Put the bar at ``x`` between the rows ``top`` and ``bottom``; choose the ticks that fit."""
        self.x = x + 14 * self.k
        self.top, self.bottom = top, max(bottom, top + 1.0)
        th = line_height(self.tick_font)
        most = int((self.bottom - self.top) // (2.2 * th)) + 1
        if most < len(self.ticks):
            self.ticks, self.step = nice_ticks(self.lo, self.hi, most)
            self.labels = tick_labels(self.ticks, self.step)
        self.caption_x = (self.x + self.bar_w + self.tick_len + self.pad + self.label_w
                          + 2 * self.pad)
        self.caption = _ellipsize(self.caption_font, self.caption_raw,
                                  max(self.bottom - self.top, 1.0)) if self.caption_raw else ""

    def y_of(self, value) -> np.ndarray:
        """Pixel row of ``value`` (``hi`` at the top)."""
        span = (self.hi - self.lo) or 1.0
        return self.bottom - (np.asarray(value, dtype=float) - self.lo) / span * (self.bottom - self.top)


class Sheet:
    """Where everything goes on a picture of ``size`` pixels (all in full-size pixels).

    From the top: the figure title (smaller, then wrapped, until it fits), the views'
    titles, the views, the legend (smaller until it fits, left out if it never does); the
    colour bar (``colourbar=(lo, hi, caption)``), if any, right of the views. Views share
    one scale (3 % padding, one common height) and fill the space between; what is left
    across is shared equally between the views, each sitting in the middle of its slot.
    A view's title is centred over it, on one line if it fits in the slot, else on two
    (name, then camera), else on three (name, camera, up), else in a smaller font: never
    clipped, never over its neighbour's.

    Parameters
    ----------
    frames : list of (str, (3, 3) float)
        :func:`skelframe.tools.render.view_frames`.
    points : (p, 3) float
        What must be seen in every view (the mesh's vertices, the joints).
    size : (int, int)
    title : str or None
    legend : list of str
        The legend's entries (their handles are drawn by the caller).
    colourbar : (float, float, str or None), optional
        Value range and caption of a colour bar.
    """

    def __init__(self, frames, points, size, title: str | None, legend: list[str],
                 colourbar=None):
        w, h = size
        self.size = size
        k = self.k = max(1.0, min(w / 1600.0, h / 900.0))
        self.margin = margin = max(4.0, 0.01 * w)
        self.gap = gap = max(12.0, 0.015 * w)
        inner = w - 2 * margin
        self.colourbar = None
        if colourbar is not None:
            lo, hi, caption = colourbar
            px = 12.5 * k
            cb = ColourBar(lo, hi, caption, k, px)
            # a small picture: smaller figures, down to 7 px, until the bar takes <= 30 %
            while cb.total_width > 0.3 * w and px > 7:
                px = max(7.0, px * 0.9)
                cb = ColourBar(lo, hi, caption, k, px)
            self.colourbar = cb
            inner = max(inner - cb.total_width, 10.0)
        y = 10 * k
        self.title = None
        if title:
            fnt = None
            px = 18 * k
            while px >= 10 * k:
                if text_width(font(px), title) <= w - 2 * margin:
                    fnt = font(px)
                    break
                px *= 0.92
            if fnt is None:
                fnt = font(max(9.0, 12 * k))
                title = wrap(fnt, title, w - 2 * margin)
            self.title, self.title_font, self.title_y = title, fnt, y
            self.title_line_h = line_height(fnt)
            y += self.title_line_h * (title.count("\n") + 1) + 12 * k
        top = y
        self.legend, bottom = [], h - 8 * k
        if legend:
            px = 12.5 * k
            while px >= 7 and self._legend_width(font(px), legend) > w - 2 * margin:
                px *= 0.92
            if px >= 7:
                self.legend, self.legend_font = legend, font(px)
                lh = max(line_height(self.legend_font), 12 * k)
                self.legend_y = h - 10 * k - lh / 2
                bottom = h - 20 * k - lh
        boxes = []
        for _, frame in frames:
            xy = points @ frame[:2].T
            boxes.append((xy.min(axis=0), xy.max(axis=0)))
        span = max(float(max(hi - lo)) for lo, hi in boxes) or 1.0
        pad = 0.03 * span
        height = max(float(hi[1] - lo[1]) for lo, hi in boxes) + 2 * pad
        widths = [float(hi[0] - lo[0]) + 2 * pad for lo, hi in boxes]
        n = len(frames)
        full = 14 * k
        forms = [[f"{name}  ({describe(fr)})" for name, fr in frames],
                 [f"{name}\n({describe(fr)})" for name, fr in frames],
                 [f"{name}\n" + describe(fr).replace(", up ", "\nup ") for name, fr in frames]]
        tries = [(forms[0], full), (forms[1], full), (forms[2], full)]
        px = full * 0.9
        while px >= 8:
            tries.append((forms[2], px))
            px *= 0.9
        tries.append((None, 8.0))                       # last resort: wrapped to the slot
        for texts, px in tries:
            fnt = font(px)
            lines = 3 if texts is None else texts[0].count("\n") + 1
            line_h = line_height(fnt)
            head = lines * line_h + 6 * k
            avail_h = max(bottom - top - head, 10.0)
            scale = min(max(inner - (n - 1) * gap, 10.0) / sum(widths), avail_h / height)
            slot_extra = (inner - scale * sum(widths)) / n
            slots = [scale * wd + slot_extra for wd in widths]
            if texts is None:
                texts = [wrap(fnt, t, max(s - 4 * k, 1.0)) for t, s in zip(forms[2], slots)]
                lines = max(t.count("\n") + 1 for t in texts)
                head = lines * line_h + 6 * k
                avail_h = max(bottom - top - head, 10.0)
                scale = min(scale, avail_h / height)
                slot_extra = (inner - scale * sum(widths)) / n
                slots = [scale * wd + slot_extra for wd in widths]
                break
            if all(text_width(fnt, t) <= s - 4 * k for t, s in zip(texts, slots)):
                break
        self.view_font, self.view_texts, self.view_line_h = fnt, texts, line_h
        # the block (titles + views) is centred vertically in the space left
        block_top = top + max(0.0, (avail_h - scale * height) / 2)
        panel_top = block_top + head
        self.view_title_y = block_top
        self.panels, self.slots = [], []
        x = margin
        for (name, frame), (lo, hi), wd, slot in zip(frames, boxes, widths, slots):
            cy = (lo[1] + hi[1]) / 2
            left = x + (slot - scale * wd) / 2
            self.panels.append(Panel(name, frame, left, panel_top, lo[0] - pad, cy + height / 2,
                                     scale * wd, scale * height, scale))
            self.slots.append((x, x + slot))
            x += slot
        if self.colourbar is not None:
            # 80 % of the views' height, in their middle, and inside the picture
            ph = scale * height
            t0 = max(panel_top + 0.1 * ph, 6 * k)
            t1 = min(panel_top + 0.9 * ph, h - 6 * k)
            self.colourbar.place(x, t0, t1)

    def _legend_width(self, fnt, legend) -> float:
        k = self.k
        return sum(28 * k + text_width(fnt, g) for g in legend) + 18 * k * (len(legend) - 1)

    def legend_items(self):
        """(handle centre x, label x, label text) of each legend entry."""
        if not self.legend:
            return []
        k = self.k
        x = (self.size[0] - self._legend_width(self.legend_font, self.legend)) / 2
        out = []
        for g in self.legend:
            out.append((x + 11 * k, x + 28 * k, g))
            x += 28 * k + text_width(self.legend_font, g) + 18 * k
        return out
