"""Every input that can allocate is sized before it is read, and only regular files are read
(issue 24, items 2, 7 and the input items of 9): the scenario file, priority maps (PNG, .npy,
NetCDF) sized by their headers against `limits.max_map_cells`, GeoJSON bounded by bytes,
vertices, features and depth, start sampling among many polygons in bounded time, holes that
touch the boundary, and the batched environment's sizes, seeds and actions.

Cases that would take the machine's memory on a regression run `anisocov validate` in a child
interpreter under an address-space limit (RLIMIT_AS) and a timeout; the bombs are tiny on disk
(a genuine 1-bit PNG of 30000 x 30000 pixels is 109 kB)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

import anisocov
from anisocov.scenario import (
    MAX_SCENARIO_BYTES,
    ScenarioError,
    read_scenario_dict,
)

SRC = Path(anisocov.__file__).resolve().parents[1]
CHILD_MEMORY = 1536 * 2**20
"""Address space of a child `anisocov validate` [bytes]: plenty for a refusal, far less than
any of the bombs below would take (3 GiB and more)."""

CHILD = """\
import resource, sys
limit = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
from anisocov.cli import main
sys.exit(main(sys.argv[2:]))
"""


def _cli(args: list[str], cwd: Path, timeout: float = 60.0) -> tuple[int, str, str, float]:
    """(exit status, stdout, stderr, seconds) of `anisocov ARGS` in a child interpreter that
    runs this checkout's code under CHILD_MEMORY bytes of address space; a hang is killed
    after `timeout` s (and fails the test)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
    env.update(MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(CHILD_MEMORY), *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return proc.returncode, proc.stdout, proc.stderr, time.monotonic() - t0


def _one_line_error(rc: int, out: str, err: str) -> str:
    """The error line of a refused `anisocov validate`: exit 2, nothing on stdout, one line."""
    assert rc == 2, (rc, out, err)
    assert out == ""
    assert "Traceback" not in err and "Warning" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("anisocov: error: "), err
    return lines[0]


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


# ------------------------------------------------------------------- the scenario file


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_a_device_as_scenario_is_not_a_regular_file(device: str) -> None:
    if not Path(device).exists():
        pytest.skip(f"no {device}")
    with pytest.raises(ScenarioError) as err:
        read_scenario_dict(device)
    msg = str(err.value)
    assert "is a character device, not a regular file" in msg and device in msg
    assert "does not exist" not in msg


def test_a_fifo_as_scenario_is_refused_at_once_by_the_cli(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    rc, out, err, took = _cli(["validate", str(fifo)], tmp_path, timeout=30)
    line = _one_line_error(rc, out, err)
    assert "scenario file" in line and "is a FIFO (named pipe), not a regular file" in line
    assert took < 30


def test_a_scenario_file_over_the_byte_limit_is_refused_unread(tmp_path: Path) -> None:
    big = tmp_path / "big.toml"
    with big.open("wb") as f:
        f.truncate(MAX_SCENARIO_BYTES + 1)  # sparse: nothing written
    with pytest.raises(ScenarioError) as err:
        read_scenario_dict(big)
    assert f"has {MAX_SCENARIO_BYTES + 1:,} bytes" in str(err.value)
    assert f"at most {MAX_SCENARIO_BYTES:,}" in str(err.value)


def test_a_scenario_nested_too_deeply_is_one_error(tmp_path: Path) -> None:
    deep = _write(tmp_path / "deep.toml", "a = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ScenarioError, match="nested too deeply"):
        read_scenario_dict(deep)
