"""Run directories never replace anyone's files: --overwrite only replaces a Mastic run
directory (status.json marker, run files only), never the current directory, a parent of
it, the scene file's folder or the home directory; a failed rerun keeps the old results;
SIGTERM leaves no temporary folder; modes follow the umask."""
import hashlib
import json
import os
import select
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from app import runstatus
from app.cli import main
from app.rundir import RunDirectory, check_target
from dem.errors import ConfigError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SCENE = """
[simulation]
steps = {steps}
[[materials]]
name = "glass"
[[balls]]
radius = 0.01
position = [0.0, 0.0, 0.02]
[[walls]]
type = "plane"
normal = [0.0, 0.0, 1.0]
"""


def snapshot(folder) -> dict:
    """Every file below ``folder`` (hidden ones included) with the SHA-256 of its bytes."""
    out = {}
    for base, dirs, files in os.walk(folder):
        for name in dirs + files:
            p = os.path.join(base, name)
            rel = os.path.relpath(p, folder)
            out[rel] = hashlib.sha256(Path(p).read_bytes()).hexdigest() if os.path.isfile(p) else "dir"
    return out


def fake_run(folder) -> None:
    """A run directory as a run leaves it (written through RunDirectory itself)."""
    with RunDirectory(str(folder)) as rd:
        rd.write_text("config.toml", "[simulation]\nsteps = 1\n")
        rd.write_json("result.json", {"steps": 1})
        rd.commit(command="run")


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("mastic: error: ")
    return err[0]


def test_the_reported_sequence_keeps_every_file(tmp_path, monkeypatch, capsys):
    """The issue's sequence: in a folder with scene.toml and notes.txt, `--out .` and then,
    as the first message said, `--out . --overwrite`. Both refuse, nothing is touched."""
    (tmp_path / "scene.toml").write_text(SCENE.format(steps=10))
    (tmp_path / "notes.txt").write_bytes(b"my notes\n\x00\xff")
    before = snapshot(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["run", "scene.toml", "--out", ".", "--quiet"]) == 2
    first = one_error_line(capsys)
    assert "--out = '.'" in first and "current directory" in first and "--overwrite" not in first
    assert main(["run", "scene.toml", "--out", ".", "--overwrite", "--quiet"]) == 2
    second = one_error_line(capsys)
    assert str(tmp_path) in second and "current directory" in second
    assert snapshot(tmp_path) == before
    assert not [n for n in os.listdir(tmp_path.parent) if ".tmp-" in n or ".old-" in n]


def test_a_folder_of_other_files_is_never_replaced(tmp_path, monkeypatch, capsys):
    """A data folder (not the cwd, not the scene's): refused with and without --overwrite,
    and the message names the folder and the files that are not a run's."""
    data = tmp_path / "data"
    data.mkdir()
    (data / "notes.txt").write_text("keep me")
    (data / "result.json").write_text("{}")          # a run's name, but no marker
    scene = tmp_path / "s" / "scene.toml"
    scene.parent.mkdir()
    scene.write_text(SCENE.format(steps=10))
    before = snapshot(tmp_path)
    for extra in ([], ["--overwrite"]):
        assert main(["run", str(scene), "--out", str(data), "--quiet", *extra]) == 2
        line = one_error_line(capsys)
        assert str(data) in line and "notes.txt" in line and "not a Mastic run directory" in line
        assert "--overwrite" not in line
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("case", ["marker and a stranger", "no marker", "sub-folder", "foreign marker"])
def test_overwrite_needs_a_marked_folder_of_run_files_only(tmp_path, case):
    run = tmp_path / "run"
    fake_run(run)
    if case == "marker and a stranger":
        (run / "plot.svg").write_text("<svg/>")
    elif case == "no marker":
        os.unlink(run / "status.json")
    elif case == "sub-folder":
        (run / "vtk").mkdir()
    else:
        (run / "status.json").write_text(json.dumps({"format": "something-else", "status": "complete"}))
    before = snapshot(tmp_path)
    with pytest.raises(ConfigError, match="never replaced") as exc:
        RunDirectory(str(run), overwrite=True)
    assert str(run) in str(exc.value)
    assert snapshot(tmp_path) == before


def test_protected_folders_are_refused_even_as_run_directories(tmp_path, monkeypatch):
    """A genuine run directory that is the cwd, a parent of the cwd, the scene's folder or a
    parent of it, or the home directory, is still not replaced; nor is an empty cwd."""
    run = tmp_path / "run"
    fake_run(run)
    inner = run / "config.toml"          # the resolved config, used as a scene file
    cases = [(run, run, [], "is the current directory"),
             (run, tmp_path, [], "is a parent of the current directory"),
             (ROOT, run, [str(inner)], "holds the scene file config.toml"),
             (ROOT, tmp_path, [str(inner)], "is a parent of the scene file's folder")]
    (tmp_path / "elsewhere").mkdir()
    before = snapshot(tmp_path)
    for cwd, out, protect, reason in cases:
        monkeypatch.chdir(cwd)
        with pytest.raises(ConfigError, match=reason):
            RunDirectory(str(out), overwrite=True, protect=protect)
    monkeypatch.setenv("HOME", str(run))
    monkeypatch.chdir(tmp_path / "elsewhere")
    with pytest.raises(ConfigError, match="is the home directory"):
        RunDirectory(str(run), overwrite=True)
    empty = tmp_path / "elsewhere"
    with pytest.raises(ConfigError, match="is the current directory"):
        RunDirectory(".", overwrite=True)
    assert snapshot(tmp_path) == before and os.listdir(empty) == []


def test_symlink_and_file_targets_are_refused(tmp_path):
    run = tmp_path / "run"
    fake_run(run)
    (tmp_path / "link").symlink_to(run)
    with pytest.raises(ConfigError, match="symbolic link"):
        RunDirectory(str(tmp_path / "link"), overwrite=True)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ConfigError, match="not a directory"):
        RunDirectory(str(tmp_path / "file"), overwrite=True)
    assert sorted(os.listdir(tmp_path)) == ["file", "link", "run"]


def test_run_directory_without_overwrite_says_how(tmp_path):
    run = tmp_path / "run"
    fake_run(run)
    with pytest.raises(ConfigError, match="holds an earlier run; pass --overwrite to replace it"):
        check_target(str(run), overwrite=False)
    check_target(str(run), overwrite=True)          # allowed: raises nothing


def test_commit_swaps_in_and_rechecks_the_target(tmp_path):
    run = tmp_path / "run"
    fake_run(run)
    with RunDirectory(str(run), overwrite=True) as rd:
        rd.write_text("history.csv", "step,time\n")
        rd.commit(command="run")
    assert sorted(os.listdir(run)) == ["history.csv", "status.json"]
    status = json.loads((run / "status.json").read_text())
    assert status["format"] == "mastic-run" and status["version"] == 1 and status["status"] == "complete"
    assert status["command"] == "run" and runstatus.read(str(run)) == status
    # a file the user put in the old run directory while the new run was going
    with RunDirectory(str(run), overwrite=True) as rd:
        rd.write_text("history.csv", "new\n")
        (run / "my-notes.txt").write_text("written during the run")
        with pytest.raises(ConfigError, match="my-notes.txt"):
            rd.commit()
    assert (run / "my-notes.txt").read_text() == "written during the run"
    assert (run / "history.csv").read_text() == "step,time\n"
    assert sorted(os.listdir(tmp_path)) == ["run"]


def test_failed_rerun_keeps_old_results_and_modes_follow_umask(tmp_path, monkeypatch, capsys):
    """A real run, then a rerun with --overwrite that fails (a junk --resume file): the old
    results stay byte for byte. Folder and files get the umask's modes (0700/0600 before)."""
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE.format(steps=20))
    run = tmp_path / "run"
    old_mask = os.umask(0o027)
    try:
        assert main(["run", str(scene), "--out", str(run), "--quiet"]) == 0
    finally:
        os.umask(old_mask)
    assert sorted(os.listdir(run)) == ["checkpoint.npz", "config.toml", "history.csv", "result.json", "status.json"]
    assert stat.S_IMODE(os.stat(run).st_mode) == 0o750
    for name in os.listdir(run):
        assert stat.S_IMODE(os.stat(run / name).st_mode) == 0o640, name
    assert runstatus.read(str(run))["status"] == "complete"
    capsys.readouterr()
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04 not really a zip")
    before = snapshot(tmp_path)
    assert main(["run", str(scene), "--out", str(run), "--overwrite", "--quiet", "--resume", str(junk)]) == 2
    line = one_error_line(capsys)
    assert str(junk) in line and "checkpoint.npz written by `mastic run`" in line
    assert snapshot(tmp_path) == before
    # and a rerun that works replaces it (the scene asks for 30 steps now)
    scene.write_text(SCENE.format(steps=30))
    assert main(["run", str(scene), "--out", str(run), "--overwrite", "--quiet"]) == 0
    assert json.loads((run / "result.json").read_text())["steps"] == 30
    assert sorted(os.listdir(tmp_path)) == ["junk.npz", "run", "scene.toml"]


def test_sigterm_mid_run_leaves_no_temporary_folder(tmp_path):
    """A real `mastic run` process sent SIGTERM once its progress bar shows steps: it exits
    143 with one line, and neither the run directory nor a hidden temp folder is left."""
    scene = tmp_path / "scene.toml"
    scene.write_text(SCENE.format(steps=5_000_000))       # far longer than the test waits
    p = subprocess.Popen([sys.executable, "-m", "app.cli", "run", str(scene), "--out", str(tmp_path / "run")],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    err = b""
    try:
        deadline = time.monotonic() + 600
        while b"mastic run" not in err:        # tqdm draws its bar after the first 1 % of steps
            assert time.monotonic() < deadline and p.poll() is None, err.decode(errors="replace")
            ready, _, _ = select.select([p.stderr], [], [], 1.0)
            if ready:
                err += os.read(p.stderr.fileno(), 4096)
        assert [n for n in os.listdir(tmp_path) if n.startswith(".run.tmp-")]     # mid-run
        p.send_signal(signal.SIGTERM)
        out, rest = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    err = (err + rest).decode(errors="replace")
    assert p.returncode == 143, err
    assert err.strip().splitlines()[-1].endswith("mastic: terminated") and "Traceback" not in err
    assert b"particle-steps/s" not in out          # no summary: the run did not finish
    assert sorted(os.listdir(tmp_path)) == ["scene.toml"]
