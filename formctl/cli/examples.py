"""Two or three examples per command, shown at the end of its ``--help``.

`formctl.cli.lazy.LazyGroup` adds them as the command's epilog. A new command adds its row
here (tests/cli/test_first.py checks that every command of `formctl.cli.COMMANDS` has two or
three and that their options exist).
"""

from __future__ import annotations

#: command → ((command line, what it does), …)
EXAMPLES: dict[str, tuple[tuple[str, str], ...]] = {
    "run": (
        ("formctl run column3", "the built-in column3 scenario, adaptive and baseline"),
        ("formctl run my.yaml --set controller.mu=0.01 --no-plots", "a file, μ overridden"),
        ("formctl run column3 --json --check", "JSON summary; exit 1 if a criterion fails"),
    ),
    "validate": (
        ("formctl validate scenarios/*.yaml", "every file checked, each reported"),
        ("formctl validate column3 --set time.dt=0.02", "a built-in scenario with an override"),
        ("formctl validate a.yaml b.yaml --json", "one JSON object per file"),
    ),
    "sweep": (
        ("formctl sweep mu", "μ over its default grid on column3"),
        ("formctl sweep 'mu=logspace(-4,0,41)' --workers 2", "41 values, two worker threads"),
        ("formctl sweep mu=0.01,0.05 dt --seeds 5 --scenario polyline3", "a 2-D grid, 5 seeds"),
    ),
    "report": (
        ("formctl report", "the report of everything under results/"),
        ("formctl report --last 20 --scenario column3", "the newest 20 column3 folders"),
        ("formctl report --compare results/column3/A results/column3/B", "two runs side by side"),
    ),
    "drive": (
        ("formctl drive --list-ports", "serial ports with their VID:PID"),
        ("formctl drive epuck3 -p /dev/rfcomm0 -p /dev/rfcomm1 -p /dev/rfcomm2", "three robots"),
        ("formctl drive column3 --robots 1 -p socket://127.0.0.1:7001 --dry-run", "one robot"),
    ),
    "emulate": (
        ("formctl emulate --robots 3", "three emulated e-puck2 on 127.0.0.1 sockets"),
        ("formctl emulate epuck3 --pty", "the scenario's robots on pseudo-terminals"),
    ),
    "track": (
        ("formctl track -S arena.yaml --camera 0 --send udp://127.0.0.1:5005", "a webcam → poses"),
        ("formctl track -S arena.yaml --video arena.mp4 --send udp://127.0.0.1:5005", "a video"),
        ("formctl track markers --ids 0-5 --size 0.05 --out markers.pdf", "markers to print"),
    ),
    "export": (
        ("formctl export results/column3/20261215-120000", "MCAP for Foxglove, in the run"),
        ("formctl export results/column3/20261215-120000 --format rosbag2", "a ROS 2 bag"),
        ("formctl export results/column3/20261215-120000 -f csv-wide", "one row per tick"),
    ),
    "animate": (
        ("formctl animate results/column3/20261215-120000", "MP4, adaptive beside baseline"),
        ("formctl animate results/column3/20261215-120000 --gif --fps 10", "a small GIF"),
    ),
    "identify": (
        ("formctl identify results/excite3/20261215-120000", "the plant of a drive, a table"),
        ("formctl identify results/column3/20261215-120000 --check", "and its replay error"),
        (
            "formctl identify bag/ -S epuck3 --map /epuck0/pose=0 --map /epuck0/cmd_vel=0 …",
            "a ROS 2 recording: poses and cmd_vel",
        ),
    ),
    "evaluate": (
        (
            "formctl evaluate bag/ --scenario column3 --map /robot0/pose=0 --map /robot1/pose=1",
            "judge a recorded ROS 2 run",
        ),
        ("formctl evaluate poses.jsonl --scenario epuck3 --t0 100", "JSON lines, clock offset"),
    ),
    "list": (
        ("formctl list --tag floor --since 7d", "last week's runs tagged floor"),
        ("formctl list --scenario column3 --name baseline", "column3 runs named …baseline…"),
        ("formctl list --results lab/results --json", "another results root, as JSON"),
    ),
    "init": (
        ("formctl init my-lab", "my-lab/scenarios/*.yaml and my-lab/results/"),
        ("formctl init . --force", "put the built-in scenarios back over edited copies"),
    ),
    "schema": (
        ("formctl schema > scenario.schema.json", "the JSON Schema for an editor"),
        ("formctl schema | jq '.properties | keys'", "the scenario's sections"),
    ),
    "compile": (
        ("formctl compile", "compile once now (make install does it)"),
        ("NUMBA_CACHE_DIR=/tmp/nc formctl compile", "keep the compiled code elsewhere"),
    ),
}


def epilog(command: str) -> str | None:
    """The examples of ``command`` as a help epilog (lines kept as they are), or None."""
    rows = EXAMPLES.get(command)
    if not rows:
        return None
    lines = ["Examples:", "", "\b"]
    for line, what in rows:
        lines += [f"  {line}", f"      {what}"]
    return "\n".join(lines)
