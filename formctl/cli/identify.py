"""`formctl identify`: the plant a recorded run was made on (`formctl.identify`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from formctl.cli import verbosity
from formctl.cli.common import ForceOption, SetOption, app, err, handles_errors, out
from formctl.cli.complete import scenarios
from formctl.cli.progress import Steps

if TYPE_CHECKING:
    from formctl.identify import recording as ident_recording


@app.command()
@handles_errors
def identify(
    run_dir: Annotated[
        Path,
        typer.Argument(
            help="a run or drive folder (results/<scenario>/<stamp>), or a recording: rosbag2 "
            "folder, .bag, .mcap, .csv or .jsonl"
        ),
    ],
    scenario: Annotated[
        Path | None,
        typer.Option(
            "--scenario",
            "-S",
            help="of a recording: its dt, robots and wheels",
            autocompletion=scenarios,
        ),
    ] = None,  # fmt: skip
    set_: SetOption = None,
    map_: Annotated[
        list[str] | None,
        typer.Option(
            "--map",
            help="SOURCE=INDEX, of a recording: a pose or command source (topic, TF child "
            "frame, table robot) → robot",
        ),
    ] = None,
    t0: Annotated[
        float | None,
        typer.Option("--t0", help="of a recording: its time of the scenario's t = 0 [s]"),
    ] = None,
    variant: Annotated[
        str, typer.Option("--variant", help="the variant of the run's timeseries.csv")
    ] = "adaptive",
    out_path: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="the plant: YAML fragment to write; default: the run's identified-plant.yaml",
        ),
    ] = None,
    force: ForceOption = False,
    check: Annotated[
        bool,
        typer.Option(
            "--check", help="replay the commands through the identified and the ideal plant"
        ),
    ] = False,
    max_delay: Annotated[
        float, typer.Option("--max-delay", help="longest command delay considered [s]")
    ] = 0.5,
    resamples: Annotated[
        int, typer.Option("--resamples", help="bootstrap resamples of the intervals")
    ] = 200,
    smooth: Annotated[
        float,
        typer.Option(
            "--smooth",
            help="fit velocities averaged over this long [s] (a pose stream that "
            "repeats or skips frames); 0: per tick",
        ),
    ] = 0.0,
    wheels: Annotated[
        bool,
        typer.Option(
            "--wheels",
            help="efficiency per wheel (left, right) instead of per body channel (v, ω): "
            "unequal wheels",
        ),
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the estimates as JSON")] = False,
) -> None:
    """Identify the plant of a recording: command delay, motor lag and efficiency per channel
    or per wheel.

    A run or drive folder holds its commands and poses; a recording made elsewhere is read as
    formctl evaluate reads it, with --scenario and its commands (geometry_msgs/Twist or
    TwistStamped, a table's v and omega) mapped to robots like its poses (--map)."""
    from rich.table import Table

    from formctl import identify as ident
    from formctl.errors import InputError
    from formctl.results.target import claim

    external = not (run_dir / "timeseries.csv").is_file() and (
        run_dir.is_file() or (run_dir / "metadata.yaml").is_file()
    )
    if not run_dir.exists():
        raise InputError(f"{run_dir}: no such folder or recording")
    if not 0.0 <= max_delay <= 10.0:
        raise InputError(f"--max-delay {max_delay:g}: must be within 0 … 10 s")
    if not 20 <= resamples <= 10000:
        raise InputError(f"--resamples {resamples}: must be within 20 … 10000")
    if not 0.0 <= smooth <= 5.0:
        raise InputError(f"--smooth {smooth:g}: must be within 0 … 5 s")
    if external:
        rec = _recording(run_dir, scenario, set_, map_, variant, t0)
        default = run_dir.parent / f"{run_dir.stem}-{ident.FRAGMENT}"
    elif scenario is not None or map_ or t0 is not None or set_:
        raise InputError(
            f"{run_dir}: --scenario, --set, --map and --t0 are for a recording; a run folder "
            "has its own"
        )
    else:
        default = run_dir / ident.FRAGMENT
    target = claim(out_path, default, force=force)
    if not external:
        rec = ident.read_run(run_dir, variant)
    with Steps("identify: bootstrap", "resamples") as step:
        fit = ident.identify(
            rec,
            max_delay=max_delay,
            resamples=resamples,
            smooth=smooth,
            wheels=wheels,
            progress=step,
        )
    result = fit.as_dict()
    result["commands"] = rec.commands
    checked = ident.check(rec, fit) if check else None
    if checked is not None:
        result["check"] = {"identified": checked.identified, "ideal": checked.ideal}
    ident.write_fragment(target, ident.fragment(fit, str(run_dir)))
    result["fragment"] = str(target)
    if as_json:
        out.print_json(json.dumps(result))
        return
    if verbosity.quiet():
        verbosity.result(target)
        return
    table = Table(
        title=f"identified plant ({fit.robots} robots, {fit.ticks} ticks, commands from "
        f"{rec.commands})"
    )
    for col in ("parameter", "estimate", "95 % interval", "R²", "residual RMS"):
        table.add_column(col, justify="right" if col != "parameter" else "left")
    d = fit.delay_ticks
    table.add_row(
        "command delay",
        f"{d.value * fit.dt:g} s ({d.value:g} ticks)",
        f"{d.low * fit.dt:g} … {d.high * fit.dt:g} s",
        "",
        "",
    )
    for name, c in fit.channels.items():
        unit = "rad/s" if name == "omega" else "m/s"
        table.add_row(
            f"actuator τ, {name}", f"{c.tau.value:.4g} s",
            f"{c.tau.low:.4g} … {c.tau.high:.4g} s", f"{c.r2:.5f}", f"{c.rms:.3g} {unit}",
        )  # fmt: skip
        table.add_row(
            f"efficiency, {name}", f"{c.efficiency.value:.4g}",
            f"{c.efficiency.low:.4g} … {c.efficiency.high:.4g}", "", "",
        )  # fmt: skip
        if c.bias is not None:
            table.add_row(
                f"m bias, {name}", f"{c.bias.value:.4g} {unit}",
                f"{c.bias.low:.4g} … {c.bias.high:.4g} {unit}", "", "",
            )  # fmt: skip
    for label, est, unit in (("lateral slip", fit.slip, "m/s"),
                             ("wheel noise", fit.wheel_noise, "steps/s")):  # fmt: skip
        if est is not None:
            table.add_row(label, f"{est.value:.3g} {unit}",
                          f"{est.low:.3g} … {est.high:.3g} {unit}", "", "")  # fmt: skip
    for label, why in fit.notes.items():
        table.add_row(label, "not estimated", why, "", "")
    out.print(table)
    if checked is not None:
        ck = Table(title="replay of the commands (pose error against the recording)")
        for col in ("plant", "position RMS", "position max", "heading max"):
            ck.add_column(col, justify="right" if col != "plant" else "left")
        for label, e in (("identified", checked.identified), ("ideal", checked.ideal)):
            ck.add_row(
                label, f"{e['position_rms_m']:.3g} m", f"{e['position_max_m']:.3g} m",
                f"{e['heading_max_rad']:.3g} rad",
            )  # fmt: skip
        out.print(ck)
    sets = " ".join(f"--set '{a}'" for a in ident.set_args(fit))
    err.print(f"plant: fragment written to {target}; as overrides: {sets}", markup=False)


def _recording(
    path: Path,
    scenario: Path | None,
    sets: list[str] | None,
    maps: list[str] | None,
    variant: str,
    t0: float | None,
) -> ident_recording.Recording:
    """The external recording at ``path`` on the scenario's ticks (`formctl.identify.external`)."""
    from formctl.cli.common import load
    from formctl.cli.export import mapping, needs
    from formctl.errors import InputError
    from formctl.identify.external import read_external

    if scenario is None:
        raise InputError(
            f"{path}: a recording: identify needs --scenario (its dt, robots and wheels)"
        )
    if path.is_dir() or path.suffix in (".bag", ".mcap"):
        needs("recording")
    return read_external(path, load(scenario, sets), mapping(maps), variant, t0)
