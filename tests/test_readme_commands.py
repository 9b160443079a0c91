"""Every shell command in README.md and docs/**/*.md runs (issue 28): the fenced ```bash,
```sh, ```shell and ```console blocks are read, each block's commands are run in a fresh
temporary directory, in order (a block is one shell session: `show > my.toml` then
`run my.toml`), and each must exit 0 and leave the files it promises (the docs' words: a run
writes result.nc, summary.json and the four figures, `--animate` coverage.gif, `--view`
view.html and frames.nc, ...) as well as every file it says it wrote.

Shortened so the whole file takes well under 90 s on two cores:
- `anisocov run` and `anisocov compare` get `--set simulation.duration=2` appended (2 simulated
  seconds; the docs' commands run 600 s);
- `compare` runs one seed (`--seeds 1`) and `compare` and `sweep` run in this process
  (`--scheduler synchronous`; the Dask cluster paths have their own tests, test_sweep*.py);
- a sweep file of examples/ is copied with its `simulation.duration=` set to 2 s and its seeds
  cut to the first one (the copy is checked to differ, so a rewritten example fails loudly);
- absolute /tmp/ paths, and `> ~/...` or `> /...` targets, are moved into the temporary
  directory; `python -m anisocov` is run as `anisocov`.
The commands run in this process through `anisocov.cli.main` (the console script's entry
point; tests/test_cli_fast.py runs the script itself), so the library is imported once.

Commands that cannot run here are listed in NOT_RUN with the reason; a command that is neither
an `anisocov` command nor listed fails `test_every_command_is_run_or_listed`, and so does a
listed command the docs no longer hold.
"""

from __future__ import annotations

import re
import shlex
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

from anisocov.cli import main
from anisocov.cli.parser import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
FENCE = re.compile(r"^```(bash|sh|shell|console)[ \t]*\n(.*?)^```", re.S | re.M)

ASSIGN = re.compile(r"^[A-Z_][A-Z0-9_]*=")
"""A shell assignment before a command (`PYTHONPATH=examples anisocov ...`)."""

DURATION = "simulation.duration=2"
"""The override that shortens every run and compare (simulated seconds)."""

RUN_FIGURES = ("fig5_coverage.png", "fig6a_distances.png", "fig6b_error.png", "trajectories.png")
"""The figures README.md says a run (and `plot`) writes."""

NOT_RUN: dict[str, str] = {
    "pip install anisocov[distributed]": "installs Zenoh (the test extra has it)",
    "python benchmarks/distributed_speed.py --agents 4,16,64 --runs 1 --duration 5": "starts "
    "up to 64 agent processes (minutes on 2 cores); tests/test_distributed_zenoh.py runs "
    "--distributed",
    "anisocov run paper --distributed --out out/paper-distributed": "starts 4 agent processes "
    "for a 600 s run; tests/test_distributed_zenoh.py runs --distributed on short ones",
    "anisocov world paper --endpoint tcp/127.0.0.1:7447 --run-id demo --out out/demo": "waits "
    "for its agents (tests/test_distributed_zenoh.py starts a world and its agents)",
    "anisocov agent --id 0 --endpoint tcp/127.0.0.1:7447 --run-id demo": "needs the world "
    "above (tests/test_distributed_zenoh.py starts a world and its agents)",
    "pip install .": "installs the package (the test runs the installed one)",
    "pip install -e .[test]": "installs the package (CI does this itself)",
    "python -m pytest": "the test suite itself",
    "python -m pytest tests/test_architecture.py -v": "a test file CI runs anyway",
    "pip install anisocov[rl]": "installs JAX and optax (~350 MB; CI tests only the NumPy "
    "inference of the shipped weights, which needs no extra)",
    "pip install anisocov[sb3]": "installs torch and Stable-Baselines3 (several GB)",
    "python benchmarks/train_learned.py --expert ours --seed 0 --iters 6 --episodes 6 --steps "
    "2000 --out out/learned": "7 minutes of DAgger; needs JAX and optax (the [rl] extra)",
    "pip install -e .[bench]": "installs the comparison simulators",
    "pip install -e .[export]": "installs the MCAP writer (the test extra has it)",
    "pip install torch --index-url https://download.pytorch.org/whl/cpu": "installs torch "
    "(hundreds of MB; the registry of download.pytorch.org is not reachable here)",
    "python examples/train_ppo.py --minutes 1 --seeds 2 --out out/rl": "needs torch",
    "anisocov compare paper --policies learned,paper,random --seeds 2 --workers 1 --trust-code "
    "--set policy.learned.model=out/rl/model.zip --set domain.width=8 --set domain.height=8 "
    "--set domain.cell=0.25 --set agents.count=2 --set agents.start_separation=4 --set "
    "simulation.duration=20 --set simulation.dt=0.1 --out out/rl/compare-ppo": "needs the model "
    "examples/train_ppo.py trains (torch)",
    "python examples/train_ppo.py --minutes 9 --seeds 10 --out out/rl": "9 minutes of PPO; "
    "needs torch",
    "python benchmarks/architecture_figure.py": "rewrites docs/img/architecture.png in the "
    "checkout",
    "git worktree add /tmp/before ab21d5f": "needs the project's git history",
    "python benchmarks/identical_datasets.py write /tmp/ident/before": (
        "needs the worktree of the line before, on PYTHONPATH (14 full-length scenarios)"
    ),
    "python benchmarks/identical_datasets.py write /tmp/ident/after": "14 full-length scenarios",
    "python benchmarks/identical_datasets.py compare /tmp/ident/before /tmp/ident/after": (
        "compares the two directories above"
    ),
    "python benchmarks/identical_datasets.py write DIR": "14 full-length scenarios",
    "/usr/bin/time -v anisocov compare paper --seeds 20 --workers 2 --out /tmp/cmp-timing "
    "--quiet": "a timing: 140 full runs on a 2-worker Dask cluster",
    "python benchmarks/results_doc.py": "regenerates docs/results.md (20 full-length seeds)",
    "python benchmarks/example_study.py": "a full study (minutes)",
    "python benchmarks/compare_irsim.py": "needs IR-SIM ([bench] extra); a timing",
    "python benchmarks/compare_irsim.py --steps 1000": "needs IR-SIM ([bench] extra); a timing",
    "python benchmarks/scaling.py": "a timing curve up to 10,000 agents (minutes)",
    "python benchmarks/performance.py": "a timing (minutes)",
    "python benchmarks/compile_profile.py": "a timing: a cold compile with an empty numba cache "
    "(~25 s of CPU)",
    "python benchmarks/performance.py --cases a b c e": "a timing (minutes)",
    "python benchmarks/performance.py --cases a b c --repeats 2 --checkouts . <before's "
    "checkout>": "a paired timing against another checkout (a placeholder path)",
    "python benchmarks/performance.py --cases e --repeats 1 --checkouts . <before's "
    "checkout>": "a paired timing against another checkout (a placeholder path)",
    "python benchmarks/first_run.py --runs 2 --cases paper --before <before's src>": (
        "a paired timing with an emptied numba cache (a placeholder path)"
    ),
    "python benchmarks/cli_latency.py --run --runs 5 --before <before's src>": (
        "a paired timing (a placeholder path)"
    ),
    "python benchmarks/cli_latency.py --run --runs 5 --before /tmp/old/src": (
        "a paired timing against another checkout"
    ),
    "python benchmarks/env_throughput.py --no-vmas --before <before's src>": (
        "a paired timing (a placeholder path)"
    ),
    "anisocov run paper --verbose": "a full 600 s run to time its phases (run's --verbose "
    "is tested in test_cli.py)",
    "python benchmarks/safety_table.py --seeds 100 --settings defaults literal": "about 1 h",
    "python benchmarks/safety_table.py --seeds 50 --scenarios obstacles warehouse campus mixed "
    "--settings defaults": "hours of runs",
    "dask scheduler": "starts a Dask cluster (a service)",
    "dask worker tcp://10.0.0.5:8786 --nthreads 1 --nworkers 8": "needs the cluster above",
    "anisocov sweep study.toml --out DIR --scheduler tcp://10.0.0.5:8786": "needs the cluster "
    "above; study.toml stands for the reader's file",
    "python benchmarks/lawnmower_swath.py": "the derivation's numbers (minutes of runs)",
    "python benchmarks/lawnmower_swath.py --runs 3": "about 4 min",
    "python benchmarks/ours_tuning.py --seeds 10": "about 25 min",
    "python benchmarks/ours_tuning.py --scenarios paper --policies ours --variant horizon=2.0": (
        "minutes of runs"
    ),
}
"""Commands of the docs that are not run here, each with the reason (the exact text, after
comments are dropped and lines joined)."""


@dataclass(frozen=True)
class Command:
    """One command of a block: its words, where its stdout goes (`cmd > file`), its text, and
    the `NAME=VALUE` assignments before it (`PYTHONPATH=examples... anisocov ...`)."""

    words: tuple[str, ...]
    stdout_to: str | None
    text: str
    env: tuple[tuple[str, str], ...] = ()


@dataclass(frozen=True)
class Block:
    """One fenced shell block: the file and line it starts at and its commands in order."""

    where: str
    commands: tuple[Command, ...]


def _commands(body: str) -> list[Command]:
    """The commands of a block's text: continuation lines joined, comments dropped, `&&`
    splitting a line into commands, `> file` recorded. `$ ` prompts (```console) dropped;
    in a console block, lines without a prompt are output and skipped."""
    lines = body.splitlines()
    if any(ln.startswith("$ ") for ln in lines):
        lines = [ln[2:] for ln in lines if ln.startswith("$ ")]
    joined, buf = [], ""
    for ln in lines:
        if ln.rstrip().endswith("\\"):
            buf += ln.rstrip()[:-1] + " "
            continue
        joined.append(buf + ln)
        buf = ""
    out = []
    for line in joined:
        lex = shlex.shlex(line, posix=True, punctuation_chars=";&|<>")
        lex.whitespace_split = True
        lex.commenters = "#"
        try:
            words = list(lex)
        except ValueError:  # an unpaired quote: a placeholder such as <before's src>
            words = line.split(" #")[0].split()
        while words:
            cut = words.index("&&") if "&&" in words else len(words)
            part, words = words[:cut], words[cut + 1 :]
            target = None
            if ">" in part:
                i = part.index(">")
                part, target = part[:i], part[i + 1]
            env = []
            while part and ASSIGN.match(part[0]):
                name, _, value = part.pop(0).partition("=")
                env.append((name, value))
            if part[:3] == ["python", "-m", "anisocov"]:  # the same command
                part = ["anisocov", *part[3:]]
            if part:
                out.append(Command(tuple(part), target, _plain(part), tuple(env)))
    return out


def _plain(words: list[str]) -> str:
    """The command as NOT_RUN spells it: its words (quotes removed) joined by spaces."""
    return " ".join(words)


def _blocks() -> list[Block]:
    found = []
    for doc in DOCS:
        text = doc.read_text()
        for m in FENCE.finditer(text):
            line = text[: m.start()].count("\n") + 1
            cmds = _commands(m.group(2))
            if cmds:
                found.append(Block(f"{doc.relative_to(ROOT)}:{line}", tuple(cmds)))
    return found


BLOCKS = _blocks()


def test_every_command_is_run_or_listed() -> None:
    """Each command is an `anisocov` command (run below) or in NOT_RUN; each NOT_RUN entry is
    still in the docs (a stale entry would hide nothing but mislead)."""
    seen = {c.text for b in BLOCKS for c in b.commands}
    unlisted = [
        f"{b.where}: {c.text}"
        for b in BLOCKS
        for c in b.commands
        if c.words[0] != "anisocov" and c.text not in NOT_RUN
    ]
    assert not unlisted, "neither run nor listed in NOT_RUN (with the reason):\n" + "\n".join(
        unlisted
    )
    stale = sorted(set(NOT_RUN) - seen)
    assert not stale, f"NOT_RUN names commands no doc holds: {stale}"
    assert len(BLOCKS) >= 15  # the extraction finds the docs' blocks (README alone has 5)


def _short(words: tuple[str, ...], tmp: Path) -> list[str]:
    """The command, shortened as the module's docstring says."""
    argv = [str(tmp / w[len("/tmp/") :]) if w.startswith("/tmp/") else w for w in words[1:]]
    cmd = argv[0]
    if cmd in ("run", "compare") and "--resume" not in argv:
        argv += ["--set", DURATION]
    if cmd == "compare":
        if "--seeds" in argv:
            argv[argv.index("--seeds") + 1] = "1"
        else:
            argv += ["--seeds", "1"]
    if cmd in ("compare", "sweep") and "--scheduler" not in argv and "--workers" not in argv:
        argv += ["--scheduler", "synchronous"]
    return argv


def _short_examples(tmp: Path) -> None:
    """examples/ copied into tmp, each sweep file's runs cut to 2 s and one seed."""
    shutil.copytree(ROOT / "examples", tmp / "examples")
    for f in (tmp / "examples").glob("*.toml"):
        text = f.read_text()
        short = re.sub(r"simulation\.duration=[0-9.]+", DURATION, text)
        short = re.sub(r"seeds = \{ start = (\d+), stop = \d+ \}", r"seeds = [\1]", short)
        if "simulation.duration" not in short:  # a sweep of the base scenario's duration
            if re.search(r"^set = \[", short, re.M):
                short = re.sub(r"^set = \[", f'set = ["{DURATION}", ', short, flags=re.M)
            else:
                short = re.sub(r"^(base = .*)$", rf'\1\nset = ["{DURATION}"]', short, flags=re.M)
        assert short != text and DURATION in short, f"{f.name}: nothing to shorten; update me"
        f.write_text(short)


def _promised(argv: list[str], stdout: str) -> list[Path]:
    """The files the docs say the command writes, and every file it says it wrote."""
    from anisocov.config.loading import load_scenario
    from anisocov.study.run_checks import default_out

    args = build_parser().parse_args(argv)
    files = [Path(m) for m in re.findall(r"^\s*wrote (\S+)", stdout, re.M)]
    if args.command == "run":
        scn = load_scenario(args.scenario, args.overrides)
        out = args.out or default_out(scn, scn.seed if args.seed is None else args.seed)
        names = ["result.nc", "summary.json"]
        names += [] if args.no_figures else list(RUN_FIGURES)
        names += ["coverage.gif"] if args.animate else []
        names += ["view.html", "frames.nc"] if args.view else []
        files += [out / n for n in names]
    elif args.command == "plot":
        src = args.result if args.result.is_dir() else args.result.parent
        files += [(args.out or src) / n for n in RUN_FIGURES]
    elif args.command == "view":
        files.append(args.html or args.dir / "view.html")
    elif args.command == "sweep":
        files += [args.out / n for n in ("sweep.json", "results.parquet", "results.csv")]
    elif args.command == "sweep-report":
        files.append(args.sweep_dir / "report" / "report.md")
    elif args.command == "compare":
        out = args.out or Path("out") / f"compare-{Path(args.scenario).stem}"
        files += [out / n for n in ("compare.md", "compare.json", "compare.parquet")]
        if not args.no_figures:
            files.append(out / "compare_covered_fraction.png")
    elif args.command == "figure":
        files.append(args.out or Path(f"fig{2 if args.which == 'sensing' else 4}_*.png"))
    return files


def _expect_output(argv: list[str], stdout: str) -> None:
    """What the commands that write no file print."""
    if argv[0] == "validate":
        assert ": OK (" in stdout
    elif argv[0] == "bound":
        assert "T_lb(0.99)" in stdout
    elif argv[0] == "show":
        assert ("paper " in stdout) if "--list" in argv else ("[simulation]" in stdout)
    elif argv[0] == "completion":
        assert "anisocov" in stdout and len(stdout.splitlines()) > 50


def _run_blocks() -> list[Block]:
    """The blocks with an `anisocov` command, less those whose every command an earlier
    block already runs (docs/compare.md repeats the README's compare)."""
    done: set[str] = set()
    out = []
    for b in BLOCKS:
        texts = {c.text for c in b.commands if c.words[0] == "anisocov"}
        if texts - done:
            out.append(b)
        done |= texts
    return out


RUN_BLOCKS = _run_blocks()


@pytest.mark.parametrize("block", RUN_BLOCKS, ids=[b.where for b in RUN_BLOCKS])
def test_block_runs(
    block: Block,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Each `anisocov` command of the block, shortened, exits 0 and leaves its files."""
    _short_examples(tmp_path)
    monkeypatch.chdir(tmp_path)
    for c in block.commands:
        if c.text in NOT_RUN:
            continue
        assert c.words[0] == "anisocov", f"{block.where}: {c.text} is not listed in NOT_RUN"
        for name, value in c.env:
            if name == "PYTHONPATH":  # the docs prepend examples/ (copied into tmp_path)
                own = re.sub(r"\$\{[^}]*\}|\$\w+", "", value)  # the reader's $PYTHONPATH kept
                for entry in reversed(own.split(":")):
                    if entry:
                        monkeypatch.syspath_prepend(str(tmp_path / entry))
            else:
                monkeypatch.setenv(name, value)
        argv = _short(c.words, tmp_path)
        rc = main(argv)
        cap = capsys.readouterr()
        assert rc == 0, f"{block.where}: `{c.text}` exited {rc}:\n{cap.err[-2000:]}"
        if c.stdout_to is not None:  # ~/... and /... are moved into the temporary directory
            target = tmp_path / c.stdout_to.lstrip("~/") if c.stdout_to[0] in "~/" else None
            target = target or Path(c.stdout_to)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(cap.out)
            assert cap.out, f"{block.where}: `{c.text}` printed nothing into {c.stdout_to}"
        _expect_output(argv, cap.out)
        for f in _promised(argv, cap.out):
            hits = sorted(Path().glob(str(f))) if "*" in str(f) else [f]
            assert hits and all(h.is_file() and h.stat().st_size > 0 for h in hits), (
                f"{block.where}: `{c.text}` did not write {f}"
            )


# ----------------------------------------------------------- transcripts of refused input

TRANSCRIPT = re.compile(
    r"^\$ ((?:mkdir -p \S+ && )?anisocov [^\n]+)\n(anisocov: error: [^\n]+)$", re.M
)
"""`$ anisocov ...` (perhaps after `mkdir -p DIR &&`) and the error line it answers."""

TRANSCRIPT_NEEDS: dict[str, str] = {
    "anisocov sweep bad.toml": "the page's bad.toml",
    "anisocov sweep huge.toml": "the page's huge.toml",
    "anisocov view runs/paper --html /no/such/dir/v.html": "a run in runs/paper",
    "anisocov view runs/paper": "a run in runs/paper with a damaged frames.nc",
}
"""Transcripts of refused input that need the files their page describes: not run here."""


def _transcripts() -> list[tuple[str, str, str]]:
    found = []
    for doc in DOCS:
        text = doc.read_text()
        for m in TRANSCRIPT.finditer(text):
            line = text[: m.start()].count("\n") + 1
            found.append((f"{doc.relative_to(ROOT)}:{line}", m.group(1), m.group(2)))
    return found


TRANSCRIPTS = _transcripts()
RUN_TRANSCRIPTS = [t for t in TRANSCRIPTS if t[1] not in TRANSCRIPT_NEEDS]
"""The transcripts run here: all but those of TRANSCRIPT_NEEDS (not collected, not skipped)."""


@pytest.mark.parametrize(
    ("where", "command", "said"), RUN_TRANSCRIPTS, ids=[t[0] for t in RUN_TRANSCRIPTS]
)
def test_a_transcript_of_refused_input_is_what_the_command_says(
    where: str,
    command: str,
    said: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """`$ anisocov ...` followed by its `anisocov: error: ...` line: the command exits 2 with
    exactly that line (the docs quote the message the reader will see)."""
    monkeypatch.chdir(tmp_path)
    *before, last = command.split(" && ")
    for step in before:  # mkdir -p DIR
        Path(shlex.split(step)[2]).mkdir(parents=True)
    rc = main(shlex.split(last)[1:])
    got = capsys.readouterr().err.strip()
    assert rc == 2 and got == said, where


def test_transcripts_are_found() -> None:
    assert len(TRANSCRIPTS) >= 6 and set(TRANSCRIPT_NEEDS) <= {t[1] for t in TRANSCRIPTS}
