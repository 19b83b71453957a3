"""dem/atomic.py: the one atomic-write helper (temp file beside, fsync, umask mode, replace)."""
import os
import stat

import pytest

from dem import atomic


@pytest.fixture
def umask():
    """Set the process umask for one test and put the old one back."""
    old = os.umask(0o022)
    os.umask(old)
    yield lambda m: os.umask(m)
    os.umask(old)


def test_failing_writer_leaves_the_old_file_and_no_temp_file(tmp_path):
    path = tmp_path / "result.json"
    path.write_bytes(b"old contents\n")
    with pytest.raises(RuntimeError, match="writer failed"):
        with atomic.replacing(path) as fh:
            fh.write(b"half of the new")
            raise RuntimeError("writer failed")
    assert path.read_bytes() == b"old contents\n"
    assert os.listdir(tmp_path) == ["result.json"]
    with pytest.raises(KeyboardInterrupt):        # Ctrl-C (and SIGTERM made an exception) too
        with atomic.replacing(path, binary=False) as fh:
            fh.write("half")
            raise KeyboardInterrupt
    assert path.read_bytes() == b"old contents\n" and os.listdir(tmp_path) == ["result.json"]


def test_write_replaces_whole_file_text_and_bytes(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("a much longer old text than the new one\n")
    assert atomic.write_text(path, "né\n") == str(path)
    assert path.read_bytes() == "né\n".encode("utf-8")
    atomic.write_bytes(str(path), b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01" and os.listdir(tmp_path) == ["a.txt"]


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o002, 0o077])
def test_modes_follow_the_umask(tmp_path, umask, mask):
    umask(mask)
    assert atomic.umask() == mask
    f = tmp_path / "f.bin"
    atomic.write_bytes(f, b"x")
    assert stat.S_IMODE(os.stat(f).st_mode) == 0o666 & ~mask
    (tmp_path / "plain").write_bytes(b"x")          # what an ordinary open() gives
    assert stat.S_IMODE(os.stat(f).st_mode) == stat.S_IMODE(os.stat(tmp_path / "plain").st_mode)
    d = atomic.make_temp_dir(str(tmp_path), ".run.tmp-")
    assert os.path.basename(d).startswith(".run.tmp-") and os.listdir(d) == []
    assert stat.S_IMODE(os.stat(d).st_mode) == 0o777 & ~mask


def test_missing_folder_is_an_error_and_creates_nothing(tmp_path):
    with pytest.raises(FileNotFoundError):
        atomic.write_bytes(tmp_path / "no" / "f.bin", b"x")
    assert os.listdir(tmp_path) == []
