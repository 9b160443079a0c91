"""The command line's habits (issue 28, item 6): -q/-v on every command with one meaning, help
texts true to behaviour, `python -m anisocov`, shell completion that completes, `show` with
the file's comments and `show --list` with descriptions, plain progress lines off a terminal,
the Dask dashboard's address."""

from __future__ import annotations

import argparse
import io
import re
import shutil
import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

from anisocov.cli import main
from anisocov.cli.parser import QUIET_HELP, SHELLS, VERBOSE_HELP, build_parser
from anisocov.config.loading import builtin_names, load_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]


def _commands() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


COMMANDS = _commands()


def _text(name: str) -> str:
    return (resources.files("anisocov") / "scenarios" / f"{name}.toml").read_text()


# ------------------------------------------------------------------------------ -q and -v


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_has_quiet_and_verbose_with_one_meaning(name: str) -> None:
    p = COMMANDS[name]
    opts = {s: a for a in p._actions for s in a.option_strings}
    assert opts["-q"] is opts["--quiet"] and opts["-q"].help == QUIET_HELP
    assert opts["-v"] is opts["--verbose"] and opts["-v"].help == VERBOSE_HELP
    with pytest.raises(Exception, match="not allowed with"):
        p.parse_args([*_minimal_args(name), "-q", "-v"])
    assert p.parse_args([*_minimal_args(name), "-q"]).quiet is True


def _minimal_args(name: str) -> list[str]:
    """Arguments that make `name`'s required positionals parse."""
    return {
        "validate": ["paper"],
        "plot": ["x"],
        "view": ["x"],
        "figure": ["sensing"],
        "sweep": ["x.toml"],
        "sweep-report": ["x"],
        "bound": ["paper"],
        "completion": ["bash"],
        "export": ["x"],
        "agent": ["--id", "0"],
    }.get(name, [])


def test_quiet_run_prints_no_progress_and_verbose_the_phases(tmp_path, capsys) -> None:
    base = ["run", "paper", "--set", "simulation.duration=2", "--no-figures"]
    assert main([*base, "--out", str(tmp_path / "a"), "-q"]) == 0
    cap = capsys.readouterr()
    chatter = [ln for ln in cap.err.splitlines() if not ln.startswith("anisocov: compiling")]
    assert chatter == [] and "covered" in cap.out and "phases:" not in cap.out
    assert main([*base, "--out", str(tmp_path / "b"), "-v"]) == 0
    cap = capsys.readouterr()
    assert "phases: setup" in cap.out
    # stderr is no terminal here: the bar is plain lines, no carriage returns
    assert "\r" not in cap.err and re.search(r"^paper: 100% \(2/2 sim s\)", cap.err, re.M)


# ------------------------------------------------------------------ help texts vs behaviour


def _all_actions() -> list[tuple[str, argparse.Action]]:
    return [(n, a) for n, p in COMMANDS.items() for a in p._actions if a.dest != "help"]


@pytest.mark.parametrize(
    ("name", "action"), _all_actions(), ids=[f"{n}:{a.dest}" for n, a in _all_actions()]
)
def test_help_claims_match_the_parser(name: str, action: argparse.Action) -> None:
    """A required positional's help claims no default; a help that names a default names the
    parser's; choices appear in the help or the usage."""
    text = action.help or ""
    assert text, f"{name} {action.dest}: no help"
    required_positional = not action.option_strings and action.nargs is None
    if required_positional:
        assert "default" not in text, f"{name} {action.dest}: required, but help: {text}"
    said = re.search(r"default:? ([^;,)]+)", text)
    if said and action.default not in (None, False, [], argparse.SUPPRESS):
        assert str(action.default) in said.group(1), f"{name} {action.dest}: {text}"
    if action.choices and not isinstance(action, argparse._SubParsersAction):
        usage = COMMANDS[name].format_usage()
        assert all(c in text or c in usage for c in action.choices)


def test_defaults_the_help_names_but_the_parser_leaves_to_the_library() -> None:
    """Help texts that name a default held elsewhere: that default is the one the help says."""
    from anisocov.study.compare import DEFAULT_POLICIES
    from anisocov.study.sweep import WORKER_TIMEOUT_S

    cmp = {a.dest: a for a in COMMANDS["compare"]._actions}
    assert f"(default: {','.join(DEFAULT_POLICIES)})" in cmp["policies"].help
    assert "default 20" in cmp["seeds"].help and cmp["seeds"].default == "20"
    swp = {a.dest: a for a in COMMANDS["sweep"]._actions}
    assert f"(default: {WORKER_TIMEOUT_S:g})" in swp["worker_timeout"].help


def test_validate_requires_its_scenario_and_show_defaults_to_paper(capsys) -> None:
    assert main(["validate"]) == 2
    assert "scenario" in capsys.readouterr().err
    assert main(["show"]) == 0
    assert tomllib.loads(capsys.readouterr().out)["name"] == "paper"


# ------------------------------------------------------------------- python -m, completion


def test_python_dash_m_anisocov_is_the_command() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "anisocov", "show", "--list"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert [ln.split()[0] for ln in out.stdout.splitlines()] == builtin_names()


def _complete(script: Path, words: list[str]) -> list[str]:
    """What bash's completion of `script` offers for `words` (the last one being typed)."""
    cword = len(words) - 1
    line = " ".join(words)
    arr = " ".join(f"'{w}'" for w in words)
    cmd = (
        f"source {script}; COMP_WORDS=({arr}); COMP_CWORD={cword}; COMP_LINE='{line}'; "
        'COMP_POINT=${#COMP_LINE}; _shtab_anisocov; printf "%s\\n" "${COMPREPLY[@]}"'
    )
    out = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, check=True)
    return sorted(w for w in out.stdout.splitlines() if w)


@pytest.mark.skipif(shutil.which("bash") is None, reason="no bash")
def test_bash_completion_completes_commands_options_choices_and_scenarios(tmp_path, capsys) -> None:
    assert main(["completion", "bash"]) == 0
    script = tmp_path / "anisocov.bash"
    script.write_text(capsys.readouterr().out)
    assert _complete(script, ["anisocov", ""]) == sorted(COMMANDS)
    assert _complete(script, ["anisocov", "sw"]) == ["sweep", "sweep-report"]
    assert _complete(script, ["anisocov", "figure", ""]) == ["avoidance", "sensing"]
    assert "--overwrite" in _complete(script, ["anisocov", "run", "--ov"])
    assert _complete(script, ["anisocov", "completion", ""]) == sorted(SHELLS)
    assert set(_complete(script, ["anisocov", "run", "pa"])) >= {"paper", "paper-timeline"}


@pytest.mark.parametrize("shell", ["zsh", "tcsh"])
def test_other_shells_scripts_name_every_command(shell: str, capsys) -> None:
    assert main(["completion", shell]) == 0
    script = capsys.readouterr().out
    assert all(name in script for name in COMMANDS)


# ------------------------------------------------------------------------------------ show


@pytest.mark.parametrize("name", builtin_names())
def test_show_keeps_every_comment_of_the_builtin_file(name: str, capsys) -> None:
    """Every comment of the file (whole-line or after a value) is in the output, and the
    values are those of the scenario (comments change no value)."""
    assert main(["show", name]) == 0
    shown = capsys.readouterr().out
    comments = [c.group(0).lstrip("# ").strip() for c in re.finditer(r"#[^\n]*", _text(name))]
    missing = [c for c in comments if c and c not in shown]
    assert not missing, missing
    assert tomllib.loads(shown) == tomllib.loads(load_scenario(name).to_toml())


def test_show_with_set_marks_the_key_and_keeps_the_replaced_comment(capsys) -> None:
    assert main(["show", "paper", "--set", "coverage.k_u=1.0"]) == 0
    shown = capsys.readouterr().out
    line = next(ln for ln in shown.splitlines() if ln.startswith("k_u = "))
    assert line.startswith("k_u = 1.0 ") and "# --set coverage.k_u=1.0" in line
    assert "[paper] k_u^cov of (19a)" in shown  # the file's comment on the replaced 0.535
    assert tomllib.loads(shown)["coverage"]["k_u"] == 1.0


def test_show_list_gives_each_builtin_its_description(capsys) -> None:
    assert main(["show", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(builtin_names())
    for name, line in zip(builtin_names(), lines, strict=True):
        got_name, got_text = line.split(maxsplit=1)
        assert got_name == name
        assert got_text == tomllib.loads(_text(name))["description"]


# ------------------------------------------------------------------------------- progress


def test_plain_progress_writes_a_line_every_step_percent() -> None:
    from anisocov.study.progress import PLAIN_STEP, PlainProgress, progress_bar

    buf = io.StringIO()
    bar = progress_bar(600, "paper", "sim s", buf)
    assert isinstance(bar, PlainProgress)
    for t in range(1, 601):  # one update per simulated second, as a run's bar gets
        bar.update(1)
        bar.set_postfix(covered=f"{t / 6:.1f}%", refresh=False)
    bar.close()
    lines = buf.getvalue().splitlines()
    assert "\r" not in buf.getvalue()
    percents = [int(re.match(r"paper: +(\d+)%", ln).group(1)) for ln in lines]
    assert percents == list(range(0, 101, PLAIN_STEP))  # 0, 5, ..., 100: 21 lines
    assert lines[-1] == "paper: 100% (600/600 sim s), covered=100.0%"
    assert lines[1] == "paper:   5% (30/600 sim s), covered=5.0%"  # the postfix set after update


def test_a_terminal_gets_tqdm() -> None:
    from tqdm import tqdm

    from anisocov.study.progress import progress_bar

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    bar = progress_bar(10, "x", "run", Tty())
    assert isinstance(bar, tqdm)
    bar.close()


# ----------------------------------------------------------------------------- dashboard


@pytest.mark.slow
def test_a_sweep_on_a_local_cluster_prints_its_dashboard(tmp_path, capsys) -> None:
    sweep = tmp_path / "s.toml"
    sweep.write_text(
        'name = "d"\nbase = "paper"\nset = ["domain.cell=0.5", "simulation.duration=1"]\n'
        'seeds = [0]\n[vary]\n"coverage.k_u" = [0.535]\n'
    )
    assert main(["sweep", str(sweep), "--workers", "1", "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert re.search(r"^anisocov: Dask dashboard \(local cluster.*\): http://\S+:\d+/status$",
                     err, re.M), err  # fmt: skip


def test_show_of_a_shown_file_is_the_same_text(tmp_path, capsys) -> None:
    """`show NAME > f.toml; show f.toml` prints f.toml again: the comments, once each, at the
    same keys (a file that kept its comments keeps them through another round)."""
    for name in ("paper", "mixed", "campus"):
        assert main(["show", name]) == 0
        first = capsys.readouterr().out
        path = tmp_path / f"{name}.toml"
        path.write_text(first)
        assert main(["show", str(path)]) == 0
        assert capsys.readouterr().out == first, name
