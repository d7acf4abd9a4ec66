"""`formctl track markers` and `formctl track board`: the robots' and anchors' markers and the
ChArUco calibration board as PDFs at true scale."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from formctl.cli.common import ForceOption, SetOption, handles_errors
from formctl.cli.track.options import (
    BoardOption,
    ScenarioOption,
    board_spec,
    need_opencv,
    out_target,
    track_app,
    write_out,
)
from formctl.cli.verbosity import result
from formctl.errors import InputError
from formctl.scenario import load_scenario


def _parse_ids(text: str) -> list[int]:
    ids: list[int] = []
    try:
        for part in text.split(","):
            a, _, b = part.strip().partition("-")
            lo, hi = int(a), int(b or a)
            if lo > hi or lo < 0:
                raise ValueError
            ids += range(lo, hi + 1)
    except ValueError:
        raise InputError(f"--ids {text!r}: expected ids like 0-5 or 1,2,7-9") from None
    return ids


@track_app.command()
@handles_errors
def markers(
    scenario: ScenarioOption = None,
    set_: SetOption = None,
    ids: Annotated[
        str | None, typer.Option(help="robot marker ids, e.g. 0-5 (default: the scenario's)")
    ] = None,
    size: Annotated[
        float | None, typer.Option(help="black square side [m] (default: tracking.marker_size)")
    ] = None,
    dictionary: Annotated[str | None, typer.Option(help="e.g. DICT_4X4_50")] = None,
    anchors: Annotated[
        bool, typer.Option("--anchors/--no-anchors", help="add the scenario's anchors")
    ] = True,
    out_: Annotated[Path, typer.Option("--out", help="PDF to write")] = Path("markers.pdf"),
    force: ForceOption = False,
) -> None:
    """A ready-to-cut PDF of robot (and anchor) markers at true scale."""
    need_opencv()
    out_ = out_target(out_, "markers.pdf", force)
    from formctl.figures.markers import Tile, pdf_bytes, sheet
    from formctl.tracking.markers import marker_bitmap, marker_cells

    s = load_scenario(scenario, set_ or [])
    tr = s.tracking
    name = dictionary or tr.dictionary
    side = size if size is not None else tr.marker_size
    if not 0.005 <= side <= 0.18:
        raise InputError(f"--size {side}: expected a marker side between 0.005 and 0.18 m")
    robot_ids = (
        _parse_ids(ids)
        if ids
        else [
            i if s.robot(i).tracker_id is None else int(s.robot(i).tracker_id or 0)
            for i in range(s.formation.robots)
        ]
    )
    cells = marker_cells(name)
    full_mm = side * 1000 * (cells + 2) / cells
    tiles = [
        Tile(
            marker_bitmap(name, i, 20),
            full_mm,
            f"robot id {i} · {side * 1000:g} mm · {name}",
            front=True,
        )
        for i in robot_ids
    ]
    if anchors:
        a_side = tr.anchor_size or tr.marker_size
        a_mm = a_side * 1000 * (cells + 2) / cells
        tiles += [
            Tile(
                marker_bitmap(name, a.id, 20),
                a_mm,
                f"anchor id {a.id} at ({a.position[0]:g}, {a.position[1]:g}) m, yaw {a.yaw:g}°",
            )
            for a in tr.anchors
        ]
    write_out(out_, pdf_bytes(sheet(tiles, f"formctl markers — {name}; cut on the dashed lines")))
    result(out_, f"{len(tiles)} markers → {out_}")


@track_app.command()
@handles_errors
def board(
    board: BoardOption = "7x5",
    square: Annotated[float, typer.Option(help="square side [m]")] = 0.035,
    marker: Annotated[float, typer.Option(help="marker side [m]")] = 0.026,
    dictionary: Annotated[str, typer.Option()] = "DICT_4X4_50",
    out_: Annotated[Path, typer.Option("--out", help="PDF to write")] = Path("board.pdf"),
    force: ForceOption = False,
) -> None:
    """A ChArUco calibration board at true scale, to print and glue on something flat."""
    need_opencv()
    out_ = out_target(out_, "board.pdf", force)
    from formctl.figures.markers import Tile, pdf_bytes, sheet

    spec = board_spec(board, square, marker, dictionary)
    w, _ = spec.extent
    label = f"ChArUco {board}, squares {square * 1000:g} mm, markers {marker * 1000:g} mm"
    write_out(out_, pdf_bytes(sheet([Tile(spec.image(100), w * 1000, label)], label)))
    result(out_, f"board → {out_}")
