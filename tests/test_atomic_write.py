"""io.atomic.write_atomic, the package's one file writer (issue 28, item 8): the mode an
ordinary open() gives under the process umask, read once (no toggling of the process-wide
umask on each write); the old file intact and no temporary left when a write fails; many
threads writing at once, each file whole and with that mode."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from anisocov.io.atomic import default_mode, write_atomic

MODES_SCRIPT = """
import os, stat, sys
from pathlib import Path
os.umask(int(sys.argv[2], 8))
d = Path(sys.argv[1])
with open(d / "plain.txt", "w") as f:  # the reference: an ordinary open()
    f.write("x")
from anisocov.io.atomic import write_atomic
write_atomic(d / "text.txt", "x")
write_atomic(d / "bytes.bin", b"x")
write_atomic(d / "callback.txt", lambda tmp: Path(tmp).write_text("x"))
for p in sorted(d.iterdir()):
    print(p.name, oct(stat.S_IMODE(p.stat().st_mode)))
"""


@pytest.mark.parametrize("umask", [0o022, 0o027, 0o077, 0o002])
def test_mode_is_that_of_an_ordinary_open(tmp_path: Path, umask: int) -> None:
    """In a fresh process with the given umask, text, bytes and a callback's file all get the
    mode open() gives there, which is 0o666 & ~umask (mkstemp alone would give 0o600)."""
    proc = subprocess.run(
        [sys.executable, "-c", MODES_SCRIPT, str(tmp_path), f"{umask:o}"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    modes = dict(line.split() for line in proc.stdout.splitlines())
    assert set(modes) == {"plain.txt", "text.txt", "bytes.bin", "callback.txt"}
    assert modes["plain.txt"] == oct(0o666 & ~umask)
    assert set(modes.values()) == {oct(0o666 & ~umask)}, modes


def test_the_umask_is_not_changed_by_writing(tmp_path: Path) -> None:
    """os.umask(x) returns the mask it replaces: the one in force after many writes is the one
    set before them."""
    before = os.umask(0o022)
    try:
        for k in range(20):
            write_atomic(tmp_path / f"f{k}", "x")
        assert os.umask(0o022) == 0o022
    finally:
        os.umask(before)


def test_contents_round_trip(tmp_path: Path) -> None:
    text = "Q ≥ C*, α = π/4\nsecond line\n"  # non-ASCII: written as UTF-8
    assert write_atomic(tmp_path / "t.txt", text) == tmp_path / "t.txt"
    assert (tmp_path / "t.txt").read_bytes() == text.encode("utf-8")
    blob = bytes(range(256)) * 3
    write_atomic(tmp_path / "b.bin", blob)
    assert (tmp_path / "b.bin").read_bytes() == blob
    write_atomic(tmp_path / "t.txt", "shorter")  # replaces, not appends or overlays
    assert (tmp_path / "t.txt").read_text() == "shorter"


@pytest.mark.parametrize("error", [OSError("disk full"), KeyboardInterrupt()])
def test_a_failed_write_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, error: BaseException
) -> None:
    """The callback writes half of the new content, then fails: the old file is as it was
    and the directory holds nothing else."""
    path = tmp_path / "result.nc"
    write_atomic(path, b"old complete content")

    def half_then_fail(tmp: str) -> None:
        Path(tmp).write_bytes(b"new, half")
        raise error

    with pytest.raises(type(error)):
        write_atomic(path, half_then_fail)
    assert path.read_bytes() == b"old complete content"
    assert [p.name for p in tmp_path.iterdir()] == ["result.nc"]


def test_a_missing_directory_is_an_error_and_writes_nothing(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        write_atomic(tmp_path / "no" / "such" / "file.txt", "x")
    assert list(tmp_path.iterdir()) == []


def test_many_threads_writing_at_once(tmp_path: Path) -> None:
    """32 threads, each writing 25 files (its own and one shared by all) through every kind of
    content: every file whole (one writer's content, never a mix), every mode default_mode(),
    which is 0o666 minus the umask in force (read here once by setting and restoring it), and
    no temporary left."""
    mask = os.umask(0o022)
    os.umask(mask)
    assert default_mode() == 0o666 & ~mask
    shared = tmp_path / "shared.txt"
    barrier = threading.Barrier(32)
    errors: list[BaseException] = []

    def work(k: int) -> None:
        try:
            barrier.wait()
            body = f"thread {k} " * 1000
            for j in range(8):
                write_atomic(tmp_path / f"t{k}-{j}.txt", body)
                write_atomic(tmp_path / f"b{k}-{j}.bin", body.encode())
                write_atomic(tmp_path / f"c{k}-{j}.txt", lambda tmp: Path(tmp).write_text(body))
            write_atomic(shared, body)
        except BaseException as err:  # re-raised in the main thread below
            errors.append(err)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(32)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    files = sorted(tmp_path.iterdir())
    assert len(files) == 32 * 24 + 1 and not [p for p in files if p.name.startswith(".")]
    assert {stat.S_IMODE(p.stat().st_mode) for p in files} == {0o666 & ~mask}
    for p in files:
        if p != shared:
            k = int(p.name[1:].split("-")[0])
            assert p.read_text() == f"thread {k} " * 1000
    text = shared.read_text()
    assert text in {f"thread {k} " * 1000 for k in range(32)}
