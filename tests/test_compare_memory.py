"""`anisocov compare --memory` (issue 26, item 3): every policy runs under the memory mode of
its row, one row per policy x mode, each saying what information its policy uses."""

from __future__ import annotations

import pytest

from anisocov.cli import main
from anisocov.config.registry import BUILTIN, INFORMATION, information_text
from anisocov.study.compare import CompareError, check_memory, run_compare


def test_memory_modes_are_checked():
    assert check_memory(None) is None
    assert check_memory("own, shared") == ["own", "shared"]
    with pytest.raises(CompareError, match=r"'owned' is not a memory mode \(allowed: own"):
        check_memory("owned")
    with pytest.raises(CompareError, match="listed twice"):
        check_memory(["own", "own"])


def test_memory_given_twice_is_refused_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", "paper", "--out", str(out), "--memory", "own"]
    rc = main([*argv, "--set", "coverage.memory=own", "--scheduler", "synchronous"])
    err = capsys.readouterr().err
    assert rc == 2 and "coverage.memory is given twice" in err
    assert not out.exists()


def test_every_builtin_declares_its_information():
    for name, entry in BUILTIN.items():
        assert entry.information, name
        assert set(entry.information) <= set(INFORMATION)
        assert "own pose" in entry.information
    # under own memory ours reads no other agent's pose and nothing shared; under shared memory
    # it divides the uncovered mass by every agent's pose
    assert "all poses" not in BUILTIN["ours"].information
    assert "shared" not in information_text("ours", "own")
    assert "all poses" not in information_text("ours", "own")
    assert information_text("ours", "shared").startswith("own pose; all poses; shared Q")
    # the lawnmower's strips are assigned centrally at t = 0
    assert "central plan" in information_text("lawnmower", "own")


def test_own_and_shared_side_by_side(tmp_path, monkeypatch):
    """Two policies x two modes are four rows. random reads no memory: its two runs cover the
    same fraction. ours reads its memory: under own memory an agent re-covers what the others
    covered and it did not see, so its two runs differ."""
    monkeypatch.chdir(tmp_path)
    out = run_compare(
        "paper",
        ["random", "ours"],
        [0],
        overrides=["simulation.duration=20"],
        scheduler="synchronous",
        bound_for=None,
        figures=False,
        memory="own,shared",
    )
    df, runs = out.table, out.runs
    assert df["policy"].tolist() == ["random (own)", "random (shared)", "ours (own)",
                                     "ours (shared)"]  # fmt: skip
    assert df["memory"].tolist() == ["own", "shared", "own", "shared"]
    assert df.loc[2, "information"] == information_text("ours", "own")
    assert out.meta["memory"] == ["own", "shared"]
    cov = dict(zip(runs["policy.name"], runs["coverage_fraction"], strict=True))
    assert cov["random (own)"] == cov["random (shared)"]
    assert cov["ours (own)"] != cov["ours (shared)"]
