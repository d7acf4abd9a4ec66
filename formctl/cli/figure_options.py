"""The options that choose how `formctl run` and `formctl sweep` draw and save their figures:
``--style``, ``--width`` and ``--figures`` → a `formctl.figures.style.Style`."""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated

import typer

from formctl.cli.complete import FIGURE_FORMATS, comma_list
from formctl.errors import InputError
from formctl.figures.style import Style


class StyleName(StrEnum):
    default = "default"
    paper = "paper"


StyleOption = Annotated[
    StyleName,
    typer.Option(
        "--style",
        help="figures for the screen (default: about 9 in wide, PNG) or for print (paper: a "
        "3.5 in column, text ≥ 7 pt as printed, vector PDF)",
    ),
]
WidthOption = Annotated[
    str | None,
    typer.Option(
        "--width",
        metavar="single|double|INCHES",
        help="figure width: single (3.5 in), double (7.16 in) or inches "
        "[default: single with --style paper, else each figure's own]",
    ),
]
FiguresOption = Annotated[
    str | None,
    typer.Option(
        "--figures",
        help="figure formats, comma-separated: png,pdf,svg [default: png; pdf with --style paper]",
        autocompletion=comma_list(FIGURE_FORMATS),
    ),
]


def figure_formats(text: str) -> tuple[str, ...]:
    """``--figures png,pdf,svg`` → the formats, each known (`FIGURE_FORMATS`), or an InputError."""
    from formctl.results.store import FIGURE_FORMATS

    formats = tuple(dict.fromkeys(f.strip().lower() for f in text.split(",") if f.strip()))
    bad = [f for f in formats if f not in FIGURE_FORMATS]
    if bad or not formats:
        raise InputError(f"--figures {text!r}: formats are {', '.join(FIGURE_FORMATS)}")
    return formats


def figure_style(style: StyleName, width: str | None, figures: str | None) -> Style:
    """The figure style of ``--style``, ``--width`` and ``--figures`` (InputError for a width
    or format that is not one)."""
    from formctl.figures.style import parse_width

    try:
        inches = None if width is None else parse_width(width)
    except ValueError as exc:
        raise InputError(f"--width {exc}") from None
    formats = None if figures is None else figure_formats(figures)
    return Style(style.value, inches, formats)
