"""How formctl's figures are sized and lettered: the screen default, or print (``paper``).

* ``default`` — figures for the screen and the report: each figure's own width (8–9 in), PNG at
  `formctl.results.store.PNG_DPI`, text at matplotlib's sizes (10 pt, legends 7–8 pt);
* ``paper`` — figures for a journal page: the width of a column (`SINGLE`, 3.5 in) or of the
  page (`DOUBLE`, 7.16 in), or any width in inches, printed at that width (no scaling, so a
  font's size is its printed size), text from ``paper.mplstyle`` (≥ 7 pt: ticks and legends
  7 pt, labels and titles 8–9 pt), legends gathered under the axes (a legend beside a 3.5 in
  panel would leave it no room), vector PDF by default.

A figure function reads the style in force (`current`), set by `using` around both the
drawing and the saving (matplotlib reads some sizes, such as a tick label's, only when the
figure is drawn). `using` applies ``paper.mplstyle`` with `matplotlib.style.context`, the
supported way to scope rcParams; the default style changes no rcParams, so its figures are
the bytes they are without it.
"""

from __future__ import annotations

import contextlib
import contextvars
import textwrap
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: Text width of a single journal column and of a two-column page [in] (IEEE, Elsevier).
SINGLE = 3.5
DOUBLE = 7.16
#: Widths a figure may be asked for [in].
WIDTHS = {"single": SINGLE, "double": DOUBLE}
MIN_WIDTH, MAX_WIDTH = 2.0, 20.0
#: The names of the styles.
STYLES = ("default", "paper")
#: Resolution of a paper figure saved as PNG [dpi] (print: 300).
PAPER_DPI = 300
#: The smallest text of a paper figure at its printed size [pt].
MIN_PRINTED_PT = 7.0
#: The rcParams of the paper style (package data beside this module).
PAPER_MPLSTYLE = Path(__file__).with_name("paper.mplstyle")


@dataclass(frozen=True)
class Style:
    """The style of the figures drawn under `using`.

    name: ``default`` or ``paper``; width: the figure width [in] (None: the figure's own, or
    `SINGLE` for ``paper``); formats: the files each figure is saved as
    (`formctl.results.store.FIGURE_FORMATS`; None: ``png``, or ``pdf`` for ``paper``)."""

    name: str = "default"
    width: float | None = None
    formats: tuple[str, ...] | None = None

    @property
    def paper(self) -> bool:
        return self.name == "paper"

    def figure_width(self, own: float) -> float:
        """The width of a figure whose own width is ``own`` [in]."""
        if self.width is not None:
            return self.width
        return SINGLE if self.paper else own

    @property
    def saved_as(self) -> tuple[str, ...]:
        """The formats each figure is written in."""
        if self.formats is not None:
            return self.formats
        return ("pdf",) if self.paper else ("png",)

    @property
    def dpi(self) -> int:
        """Resolution of a PNG and of the line thinning (pixel columns per inch)."""
        from formctl.results.store import PNG_DPI

        return PAPER_DPI if self.paper else PNG_DPI

    def size(self, points: float) -> dict[str, Any]:
        """``fontsize=points`` for a text the default style sizes itself; nothing in the paper
        style, whose sizes come from ``paper.mplstyle``."""
        return {} if self.paper else {"fontsize": points}


_CURRENT: contextvars.ContextVar[Style | None] = contextvars.ContextVar("style", default=None)
_DEFAULT = Style()


def current() -> Style:
    """The style in force (`using`), else the default."""
    return _CURRENT.get() or _DEFAULT


@contextlib.contextmanager
def using(style: Style) -> Iterator[Style]:
    """Draw and save figures in ``style`` within the block (the paper style's rcParams through
    `matplotlib.style.context`, on top of the rcParams in force)."""
    token = _CURRENT.set(style)
    try:
        if style.paper:
            import matplotlib.style

            with matplotlib.style.context(str(PAPER_MPLSTYLE)):
                yield style
        else:
            yield style
    finally:
        _CURRENT.reset(token)


def save(folder: Any, name: str, fig: Any) -> list[str]:
    """Write ``fig`` to ``folder`` (a `formctl.results.store.ResultFolder`) as ``name``'s stem
    (``sweep.png`` → ``sweep``) in each format of the style in force (`Style.saved_as`, PNG at
    `Style.dpi`); the names written."""
    style = current()
    stem = name.removesuffix(".png")
    return [folder.write_figure(f"{stem}.{f}", fig, style.dpi).name for f in style.saved_as]


def parse_width(text: str) -> float:
    """``single`` (3.5 in), ``double`` (7.16 in) or a width in inches → inches; ValueError for
    anything else or a width outside [`MIN_WIDTH`, `MAX_WIDTH`]."""
    key = text.strip().lower()
    if key in WIDTHS:
        return WIDTHS[key]
    try:
        inches = float(key.removesuffix("in").strip())
    except ValueError:
        raise ValueError(f"{text!r}: single, double or a width in inches") from None
    if not MIN_WIDTH <= inches <= MAX_WIDTH:
        raise ValueError(f"{text!r}: a width from {MIN_WIDTH:g} to {MAX_WIDTH:g} in")
    return inches


def title(fig: Any, text: str) -> None:
    """``fig``'s title; in the paper style wrapped to the figure's width (at 0.6 em a
    character, DejaVu Sans' mean advance), so that no word is cut at the page's edge."""
    if not current().paper:
        fig.suptitle(text)
        return
    import matplotlib

    points = matplotlib.font_manager.FontProperties(
        size=matplotlib.rcParams["figure.titlesize"]
    ).get_size_in_points()
    chars = max(20, int(fig.get_figwidth() * 72 / (0.6 * points)))
    fig.suptitle("\n".join(textwrap.wrap(text, chars)))


def fit_label(text: str, inches: float) -> str:
    """An axis label; in the paper style with its unit (`` [m]``) on a line of its own when
    the label, at 0.6 em a character, would be longer than ``inches`` (the axis' length)."""
    if not current().paper or " [" not in text:
        return text
    import matplotlib

    points = matplotlib.font_manager.FontProperties(
        size=matplotlib.rcParams["axes.labelsize"]
    ).get_size_in_points()
    if len(text) * 0.6 * points / 72 <= inches:
        return text
    head, _, unit = text.rpartition(" [")
    return f"{head}\n[{unit}"


#: Legends outside the axes, to the right, never on the data (the default style).
OUTSIDE: dict[str, Any] = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0}


def legend(axes: Sequence[Any], points: float = 8.0, **kwargs: Any) -> None:
    """The legend of ``axes`` (the figure's first axes holding the entries): beside the first
    axes, outside it, at ``points`` in the default style; in the paper style one legend of
    every entry of ``axes`` (repeated labels once) under the figure, in two columns (four on a
    figure 5 in wide or more)."""
    if not axes:
        return
    if not current().paper:
        axes[0].legend(fontsize=points, **OUTSIDE, **kwargs)
        return
    handles, labels = [], []
    for ax in axes:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(h)
                labels.append(label)
    if handles:
        kwargs.pop("title_fontsize", None)
        axes[0].figure.legend(
            handles,
            labels,
            loc="outside lower center",
            ncols=2 if axes[0].figure.get_figwidth() < 5 else 4,
            frameon=False,
            **kwargs,
        )
