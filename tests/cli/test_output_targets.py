"""Where the commands that write to a path the user names write: never over what formctl did
not write (export, animate, report, track's log and PDFs).

A folder given as ``--out`` receives the export inside it and keeps everything it held; an
existing file is replaced only with ``--force``; a bag folder is replaced only by a bag, and only
when it holds nothing else; a write that fails (a full disk) leaves no partial output and the
earlier export intact.
"""

from __future__ import annotations

import json
import os
import select
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from formctl.cli import app

#: Short runs with their figures (the reports below then copy them instead of drawing them again).
RUN = ["--set", "time.duration=1", "--set", "time.settle=0.5", "--json"]


def cli(*args: str) -> tuple[int, str, str]:
    r = CliRunner().invoke(app, list(args))
    return r.exit_code, r.stdout, r.stderr


def tree(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` with its bytes: what a command must leave alone."""
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results root with more than the exported run: the run, and a copy of its folder under
    another name."""
    root = tmp_path_factory.mktemp("results")
    code, stdout, stderr = cli("run", "--out", str(root), *RUN)
    assert code == 0, stderr
    first = Path(json.loads(stdout)["run_dir"])
    shutil.copytree(first, first.with_name(first.name + "-again"))
    return root


@pytest.fixture()
def run_dir(results: Path) -> Path:
    return sorted(results.glob("column3/*"))[0]


def test_a_folder_given_as_out_gets_the_bag_inside_and_keeps_its_files(run_dir, tmp_path):
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "lab-book.txt").write_text("three weeks of measurements\n")
    before = tree(notes)
    code, stdout, stderr = cli("export", str(run_dir), "-f", "rosbag2", "--out", str(notes))
    assert code == 0, stderr
    assert Path(stdout.strip()) == notes / "column3.rosbag2"
    assert (notes / "column3.rosbag2" / "metadata.yaml").is_file()
    after = tree(notes)
    assert {k: after[k] for k in before} == before


def test_exporting_into_the_results_root_deletes_no_run(results, run_dir):
    before = tree(results)
    code, stdout, stderr = cli("export", str(run_dir), "-f", "rosbag2", "--out", str(results))
    assert code == 0, stderr
    after = tree(results)
    assert {k: after[k] for k in before} == before
    assert Path(stdout.strip()).parent == results
    code, _, stderr = cli("export", str(run_dir), "-f", "rosbag2", "--out", str(results))
    assert code == 2 and "--force" in stderr and len(stderr.strip().splitlines()) == 1
    assert {k: tree(results)[k] for k in before} == before


@pytest.mark.parametrize("fmt", ["mcap", "parquet", "csv-wide"])
def test_an_existing_file_is_replaced_only_with_force(run_dir, tmp_path, fmt):
    notes = tmp_path / "notes.txt"
    notes.write_text("not formctl's\n")
    code, _, stderr = cli("export", str(run_dir), "-f", fmt, "--out", str(notes))
    assert code == 2 and len(stderr.strip().splitlines()) == 1, stderr
    assert str(notes) in stderr and notes.read_text() == "not formctl's\n"
    code, stdout, stderr = cli("export", str(run_dir), "-f", fmt, "--out", str(notes), "--force")
    assert code == 0, stderr
    assert notes.read_bytes() != b"not formctl's\n" and Path(stdout.strip()) == notes


def test_a_bag_folder_is_replaced_only_with_force_and_only_when_it_is_just_a_bag(run_dir, tmp_path):
    bag = tmp_path / "rec.rosbag2"
    code, _, stderr = cli("export", str(run_dir), "-f", "rosbag2", "--out", str(bag))
    assert code == 0, stderr
    first = tree(bag)
    code, _, stderr = cli("export", str(run_dir), "-f", "rosbag2", "--out", str(bag))
    assert code == 2 and "--force" in stderr and tree(bag) == first
    code, _, stderr = cli("export", str(run_dir), "-f", "rosbag2", "--out", str(bag), "--force")
    assert code == 0, stderr and sorted(tree(bag)) == sorted(first)
    (bag / "my-analysis.ipynb").write_text("{}")
    code, stdout, stderr = cli(
        "export", str(run_dir), "-f", "rosbag2", "--out", str(bag), "--force"
    )
    # a folder holding more than a bag is a folder like any other: the export goes inside it
    assert code == 0, stderr
    assert (bag / "my-analysis.ipynb").read_text() == "{}"
    assert Path(stdout.strip()) == bag / "column3.rosbag2"


def test_the_default_target_in_the_run_folder_is_formctls_and_exported_again(run_dir):
    for fmt, name in (("mcap", "column3.mcap"), ("rosbag2", "column3.rosbag2")):
        for _ in range(2):
            code, stdout, stderr = cli("export", str(run_dir), "-f", fmt)
            assert code == 0, stderr
            assert Path(stdout.strip()) == run_dir / name


def test_a_file_where_a_bag_would_go_or_a_missing_parent_is_one_line(run_dir, tmp_path):
    (tmp_path / "a-file").write_text("x")
    cases = [
        ("rosbag2", tmp_path / "a-file"),
        ("mcap", tmp_path / "missing" / "x.mcap"),
        ("rosbag2", tmp_path / "missing" / "x.rosbag2"),
    ]
    for fmt, out in cases:
        code, _, stderr = cli("export", str(run_dir), "-f", fmt, "--out", str(out))
        assert code == 2 and len(stderr.strip().splitlines()) == 1, (fmt, out, stderr)
    assert (tmp_path / "a-file").read_text() == "x"
    assert not (tmp_path / "missing").exists()


def test_animate_keeps_an_existing_file_unless_forced(run_dir, tmp_path):
    video = tmp_path / "talk.mp4"
    video.write_bytes(b"the conference talk")
    args = ["animate", str(run_dir), "--fps", "2", "--width", "480", "--gif"]
    code, _, stderr = cli(*args, "--out", str(video))
    assert code == 2 and video.read_bytes() == b"the conference talk", stderr
    code, stdout, stderr = cli(*args, "--out", str(tmp_path))
    assert code == 0 and Path(stdout.strip()) == tmp_path / "animation.gif", stderr
    assert video.read_bytes() == b"the conference talk"


#: The file-size limit of `FULL_DISK`'s children [bytes].
FSIZE = 64 * 1024

#: ``formctl`` under a file-size limit, each command in a child process of its own, forked from
#: this launcher once it has loaded the export command: for each request on stdin (JSON: the file
#: for the child's stderr, formctl's arguments) the child takes the limit and runs
#: `formctl.cli.main` as the console script does, stdin and stdout /dev/null; the launcher
#: answers with the child's exit code.
FULL_DISK = f"""
import json, os, resource, sys
if "OPENBLAS_NUM_THREADS" not in os.environ and "OMP_NUM_THREADS" not in os.environ:
    os.environ["OPENBLAS_NUM_THREADS"] = "1"  # as formctl.cli.main sets it, before numpy
import formctl.cli, formctl.cli.export, formctl.results.export.mcap_file
import formctl.results.export.rosbag
for line in sys.stdin:
    err, *args = json.loads(line)
    pid = os.fork()
    if pid == 0:
        resource.setrlimit(resource.RLIMIT_FSIZE, ({FSIZE}, {FSIZE}))
        os.dup2(os.open(os.devnull, os.O_RDWR), 0)
        os.dup2(0, 1)
        os.dup2(os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), 2)
        sys.argv = ["formctl", *args]
        formctl.cli.main()
        sys.exit(0)
    print(os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]), flush=True)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_FSIZE as a full disk")
def test_a_full_disk_leaves_the_earlier_bag_and_no_partial_one(run_dir, tmp_path, tmp_path_factory):
    """A file-size limit makes every write past it fail with EFBIG, as a full disk would; the
    export fails with one line, the bag written before is untouched and no temporary is left."""
    bag = tmp_path / "rec.rosbag2"
    code, _, stderr = cli("export", str(run_dir), "-f", "rosbag2", "--out", str(bag))
    assert code == 0, stderr
    first = tree(tmp_path)
    errs = tmp_path_factory.mktemp("full-disk")
    launcher = subprocess.Popen(
        [sys.executable, "-c", FULL_DISK],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its group, children included, ends with it below
    )
    assert launcher.stdin is not None and launcher.stdout is not None
    try:
        # -q: no progress lines (one every 3 s of work off a terminal, as on a loaded machine)
        # beside the one line of the error
        for fmt, out in (("rosbag2", bag), ("mcap", tmp_path / "rec.mcap")):
            err = errs / f"{fmt}.stderr"
            args = ["export", str(run_dir), "-f", fmt, "--out", str(out), "--force", "-q"]
            launcher.stdin.write(json.dumps([str(err), *args]) + "\n")
            launcher.stdin.flush()
            assert select.select([launcher.stdout], [], [], 120)[0], f"{fmt}: no end in 120 s"
            answer = launcher.stdout.readline()
            assert answer, "the launcher ended"
            stderr = err.read_text()
            assert int(answer) == 3, stderr
            assert len(stderr.strip().splitlines()) == 1 and "Traceback" not in stderr, stderr
            assert tree(tmp_path) == first, fmt
            assert sorted(p.name for p in tmp_path.iterdir()) == ["rec.rosbag2"]
    finally:
        launcher.stdin.close()
        try:
            launcher.wait(10)
        except subprocess.TimeoutExpired:  # a child that never ended
            os.killpg(launcher.pid, signal.SIGKILL)
            launcher.wait()


def test_a_report_never_writes_into_a_folder_it_did_not_make(results, tmp_path):
    mine = tmp_path / "paper"
    (mine / "figures").mkdir(parents=True)
    (mine / "figures" / "fig1.png").write_bytes(b"my figure")
    (mine / "index.html").write_text("my page")
    before = tree(mine)
    code, _, stderr = cli("report", str(results), "--out", str(mine), "--format", "md")
    assert code == 2 and "--force" in stderr and tree(mine) == before, stderr
    code, _, stderr = cli("report", str(results), "--out", str(mine), "--format", "md", "--force")
    assert code == 0, stderr
    # forced, it adds its own files and removes none of the folder's
    assert tree(mine)["figures/fig1.png"] == b"my figure" and tree(mine)["index.html"] == b"my page"
    ours = tmp_path / "report"
    for _ in range(2):  # a folder the report wrote is rebuilt in place
        code, _, stderr = cli("report", str(results), "--out", str(ours), "--format", "md")
        assert code == 0, stderr
        assert (ours / "report.md").is_file()


def test_track_keeps_an_existing_log_and_pdfs(tmp_path):
    pytest.importorskip("cv2")
    log = tmp_path / "track.csv"
    log.write_text("t,id\n1,2\n")
    code, _, stderr = cli("track", "--log", str(log), "--video", str(tmp_path / "none.mp4"))
    assert code == 2 and "--log" in stderr and log.read_text() == "t,id\n1,2\n", stderr
    pdf = tmp_path / "markers.pdf"
    pdf.write_bytes(b"%PDF my poster")
    code, _, stderr = cli("track", "markers", "--out", str(pdf))
    assert code == 2 and pdf.read_bytes() == b"%PDF my poster", stderr
    code, _, stderr = cli("track", "markers", "--out", str(tmp_path))  # holds markers.pdf
    assert code == 2 and pdf.read_bytes() == b"%PDF my poster", stderr
    (tmp_path / "prints").mkdir()
    code, _, stderr = cli("track", "markers", "--out", str(tmp_path / "prints"))
    assert code == 0 and (tmp_path / "prints" / "markers.pdf").stat().st_size > 100, stderr
    code, _, stderr = cli("track", "markers", "--out", str(pdf), "--force")
    assert code == 0 and pdf.read_bytes().startswith(b"%PDF") and pdf.stat().st_size > 100


def test_a_track_log_that_appears_meanwhile_is_not_replaced(tmp_path):
    from formctl.errors import RunError
    from formctl.tracking.outputs import TrackLog

    path = tmp_path / "track.csv"
    log = TrackLog(path)
    path.write_text("someone else's\n")
    with pytest.raises(RunError, match="exists"):
        log._open()
    assert path.read_text() == "someone else's\n"
