"""Nothing runs that the user did not ask to run (issue 24): a checkpoint cannot name code, a
scenario that names a module runs only with --trust-code, validate and show never import it, a
step that cannot finish answers SIGTERM, and a failing user policy keeps its partial result.

Each case here ran code, hung or traced back on the code before issue 24 (4348f3d)."""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from anisocov import load_scenario
from anisocov.config.sections import ScenarioError
from anisocov.policies import UntrustedCode, policy_names
from anisocov.sim.checkpoint import (
    ALLOWED,
    CHECKPOINT_NAME,
    FORMAT,
    MAGIC,
    CheckpointError,
    decode_checkpoint,
    encode_checkpoint,
)
from anisocov.sim.simulation import PolicyFailure, Simulation

TINY = ["domain.cell=0.5", "simulation.duration=3"]
TINY_ARGS = [a for kv in TINY for a in ("--set", kv)]
ONE_AGENT = ["agents.count=1", "agents.poses=[[2.0, 7.5, 0.0]]", "supervisor.enabled=false"]


def _cli(*argv: str, cwd: Path, path: Path | None = None, timeout: float = 120) -> tuple[int, str]:
    """`anisocov ARGV` in a fresh process (with `path` on PYTHONPATH): (exit status, stderr)."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    if path is not None:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(path), env.get("PYTHONPATH")) if p)
    done = subprocess.run(
        [sys.executable, "-m", "anisocov.cli", *argv],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False,
    )  # fmt: skip
    return done.returncode, done.stdout + done.stderr


def _marker_module(where: Path, name: str = "markmod") -> Path:
    """A module that leaves a file when it is imported and when its function or policy runs."""
    (where / f"{name}.py").write_text(
        "import numpy as np, pathlib\n"
        "pathlib.Path(__file__).with_name('IMPORTED').write_text('yes')\n"
        "from anisocov.policies.base import Policy\n"
        "class Straight(Policy):\n"
        "    name = 'straight'\n"
        "    def nominal(self, obs):\n"
        "        pathlib.Path(__file__).with_name('RAN').write_text('yes')\n"
        "        return np.column_stack([np.full(len(obs.poses), 0.5), np.zeros(len(obs.poses))])\n"
        "def act(obs):\n"
        "    pathlib.Path(__file__).with_name('RAN').write_text('yes')\n"
        "    return np.zeros(2)\n"
    )
    return where / "IMPORTED"


# ------------------------------------------------------------------------------ checkpoints


def _forge(payload: bytes, header: dict[str, object]) -> bytes:
    """A checkpoint file around `payload` with a correct digest (anyone can compute it)."""
    head = json.dumps(header, sort_keys=True).encode()
    body = MAGIC + (FORMAT).to_bytes(4, "big") + len(head).to_bytes(4, "big") + head + payload
    return body + hashlib.sha256(body).digest()


def _header_of(data: bytes) -> dict[str, object]:
    n = int.from_bytes(data[len(MAGIC) + 4 : len(MAGIC) + 8], "big")
    return json.loads(data[len(MAGIC) + 8 : len(MAGIC) + 8 + n])


def _stack_global_call(module: str, name: str, args: tuple[object, ...]) -> bytes:
    """Protocol-4 pickle opcodes: STACK_GLOBAL(module, name), then REDUCE with `args`."""
    inner = pickle.dumps(args, protocol=4)[2:-1]  # the tuple's opcodes without PROTO and STOP
    mod, nam = module.encode(), name.encode()
    return (
        b"\x80\x04"
        + b"\x8c" + bytes([len(mod)]) + mod
        + b"\x8c" + bytes([len(nam)]) + nam
        + b"\x93" + inner + b"R."
    )  # fmt: skip


def test_a_dotted_name_through_an_admitted_module_is_refused(tmp_path: Path) -> None:
    """STACK_GLOBAL("anisocov.view.render", "subprocess.Popen") resolved to subprocess.Popen, which
    the old prefix test admitted, and REDUCE ran the command: now nothing outside the exact
    allow-list resolves and the command does not run."""
    marker = tmp_path / "pwned"
    good = encode_checkpoint(Simulation(load_scenario("paper", TINY)))
    for module, name in [
        ("anisocov.view.render", "subprocess.Popen"),
        ("anisocov.sim.simulation", "signal.signal.__self__.__builtins__"),
        ("anisocov.cli.parser", "Parser"),  # a class of anisocov's, but not one of the state
    ]:
        payload = _stack_global_call(module, name, (["touch", str(marker)],))
        forged = _forge(payload, {**_header_of(good), "payload_bytes": len(payload)})
        with pytest.raises(CheckpointError, match=f"may not name {module}.{name}"):
            decode_checkpoint(forged)
        time.sleep(0.05)  # a Popen would have created it by now
        assert not marker.exists()
    assert all(":" not in m and "." not in n.replace(".Options", "") for m, n in ALLOWED)


def test_resume_of_a_forged_checkpoint_runs_nothing_and_exits_2(tmp_path: Path) -> None:
    """The reported attack, end to end: `anisocov run --resume DIR` on the forged file."""
    marker = tmp_path / "pwned"
    good = encode_checkpoint(Simulation(load_scenario("paper", TINY)))
    payload = _stack_global_call(
        "anisocov.view.render", "subprocess.Popen", (["touch", str(marker)],)
    )
    run = tmp_path / "run"
    run.mkdir()
    (run / CHECKPOINT_NAME).write_bytes(
        _forge(payload, {**_header_of(good), "payload_bytes": len(payload)})
    )
    code, err = _cli("run", "--resume", str(run), "--quiet", cwd=tmp_path)
    assert code == 2, err
    assert (
        err.strip().count("\n") == 0 and "may not name anisocov.view.render.subprocess.Popen" in err
    )
    time.sleep(0.2)
    assert not marker.exists()
    assert sorted(p.name for p in run.iterdir()) == [CHECKPOINT_NAME]


def test_every_builtin_policy_and_state_round_trips_through_the_allow_list() -> None:
    """The allow-list is complete for what anisocov writes: each built-in policy (but
    `learned`, whose model is code), own memory, the NumPy engine, polygons, occlusion, a
    priority map and a mixed team checkpoint and load back to the same state."""
    cases = [["policy.name=" + p] for p in policy_names() if p != "learned"]
    cases += [["coverage.memory='own'"], ["simulation.kernel='numpy'"],
              ["supervisor.transit='simulate'", "faults.pose_noise_xy=0.1"]]  # fmt: skip
    worlds = [("paper", c) for c in cases] + [
        ("warehouse", []), ("campus", []), ("mixed", []), ("obstacles", ["policy.name=ours"]),
        ("paper", ["obstacles.circles=[{x = 7.5, y = 7.5, radius = 1.0}]",
                   'priority.presets=[{kind = "zone", x = 3, y = 3, radius = 2, level = 2}]',
                   "faults.freeze=[{agent = 0, time = 0.1}]"]),
    ]  # fmt: skip
    for name, over in worlds:
        sim = Simulation(load_scenario(name, ["simulation.duration=0.2", *over]))
        sim.advance()
        back = decode_checkpoint(encode_checkpoint(sim)).simulation
        assert back.step_index == sim.step_index == 4
        np.testing.assert_array_equal(back.poses, sim.poses)
        np.testing.assert_array_equal(back.q_total, sim.q_total)
        assert type(back.policy) is type(sim.policy)


def test_a_checkpoint_whose_scenario_names_code_or_breaks_the_limits_is_refused(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A pickle restores a scenario without validating it: the checkpoint's scenario is
    validated again (limits included) and may not name code, whatever the digest says."""
    import anisocov.sim.checkpoint as ck

    sim = Simulation(load_scenario("paper", TINY))
    scn = sim.setup.scenario
    named = scn.model_copy(update={"policy": scn.policy.model_copy(update={"name": "os:system"})})
    sim.setup = sim.setup.__class__(**{**sim.setup.__dict__, "scenario": named})
    monkeypatch.setattr(ck, "_check_policy", lambda s: None)  # as a forger's own writer would
    with pytest.raises(CheckpointError, match="names code to run"):
        decode_checkpoint(encode_checkpoint(sim))
    huge = scn.model_copy(
        update={"simulation": scn.simulation.model_copy(update={"dt": 1e-300})}
    )  # 3e300 steps: refused by limits.max_steps when loaded from a file
    sim.setup = sim.setup.__class__(**{**sim.setup.__dict__, "scenario": huge})
    with pytest.raises(CheckpointError, match=r"scenario is not valid.*max_steps"):
        decode_checkpoint(encode_checkpoint(sim))


# ---------------------------------------------------------------------------- trust in code


def test_validate_and_show_never_import_a_policy_module(tmp_path: Path) -> None:
    """`validate` and `show` imported `policy.name = "mod:Class"` (a marker module wrote its
    file): now they check the name's form only, and validate says what it did not check."""
    imported = _marker_module(tmp_path)
    args = ["--set", 'policy.name="markmod:Straight"', *TINY_ARGS]
    code, out = _cli("validate", "paper", *args, cwd=tmp_path, path=tmp_path)
    assert code == 0, out
    assert "OK" in out and "not checked: policy.name = 'markmod:Straight'" in out
    code, out = _cli("show", "paper", *args, cwd=tmp_path, path=tmp_path)
    assert code == 0 and 'name = "markmod:Straight"' in out, out
    assert not imported.exists()
    code, out = _cli("validate", "paper", "--set", 'policy.name="os.path:join;rm"', cwd=tmp_path)
    assert code == 2 and "not an import path of the form 'package.module:Name'" in out


def test_run_refuses_code_named_in_data_unless_trusted(tmp_path: Path) -> None:
    """Without --trust-code: one line, exit 2, nothing imported, nothing written. With it: the
    policy runs (its marker appears) and the result is written."""
    imported = _marker_module(tmp_path)
    out = tmp_path / "out"
    args = ["--set", 'policy.name="markmod:Straight"', *TINY_ARGS, "--quiet", "--no-figures"]
    code, err = _cli("run", "paper", *args, "--out", str(out), cwd=tmp_path, path=tmp_path)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "--trust-code" in lines[0] and "module 'markmod'" in lines[0]
    assert not imported.exists() and not out.exists()
    code, err = _cli("run", "paper", *args, "--out", str(out), "--trust-code",
                     cwd=tmp_path, path=tmp_path)  # fmt: skip
    assert code == 0, err
    assert (tmp_path / "RAN").exists() and (out / "result.nc").is_file()


def test_a_learned_models_function_and_sb3_file_need_trust(tmp_path: Path) -> None:
    """`[policy.learned] model = "module:function"` called any callable (`os:system` ran with
    the observation), and a saved SB3 file unpickles code on load: both are refused without
    --trust-code, and with it the SB3 load warns that the file's code runs."""
    imported = _marker_module(tmp_path)
    base = ["--set", "policy.name=learned", *TINY_ARGS, "--quiet", "--no-figures"]
    fn = ["--set", 'policy.learned.model="markmod:act"']
    code, err = _cli("run", "paper", *base, *fn, "--out", "a", cwd=tmp_path, path=tmp_path)
    assert code == 2 and "policy.learned.model = 'markmod:act' imports module" in err, err
    assert not imported.exists() and not (tmp_path / "a").exists()
    code, err = _cli("run", "paper", *base, *fn, "--out", "a", "--trust-code",
                     cwd=tmp_path, path=tmp_path)  # fmt: skip
    assert code == 0 and (tmp_path / "RAN").exists(), err
    (tmp_path / "model.zip").write_bytes(b"PK\x05\x06" + bytes(18))  # an (empty) zip file
    sb3 = ["--set", f'policy.learned.model="{tmp_path / "model.zip"}"']
    code, err = _cli("run", "paper", *base, *sb3, "--out", "b", cwd=tmp_path)
    assert code == 2 and "Stable-Baselines3" in err and "--trust-code" in err, err
    code, err = _cli("run", "paper", *base, *sb3, "--out", "b", "--trust-code", cwd=tmp_path)
    assert "runs code stored in the file" in err  # the warning, whatever the load gives then


def test_validate_refuses_a_learned_policy_without_a_model(tmp_path: Path) -> None:
    """`validate` said OK for `learned` with no model or a missing file, which `run` refused."""
    for model, says in [("nothing", "neither 'module:function' nor an existing file"),
                        (str(tmp_path / "gone.zip"), "no such file"),
                        (str(tmp_path / "gone.npz"), "no such file")]:  # fmt: skip
        code, out = _cli("validate", "paper", "--set", "policy.name=learned",
                         "--set", f'policy.learned.model="{model}"', cwd=tmp_path)  # fmt: skip
        assert code == 2 and says in out, out


def test_the_python_api_needs_the_same_opt_in(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    imported = _marker_module(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    scn = load_scenario("paper", [*TINY, *ONE_AGENT, 'policy.name="markmod:Straight"'])
    with pytest.raises(UntrustedCode, match="trust_code=True"):
        Simulation(scn)
    assert not imported.exists()
    ds = Simulation(scn, trust_code=True).run().dataset
    assert ds["pos_x"].values[-1, 0] == pytest.approx(2.0 + 0.5 * 3.0, abs=1e-9)
    sys.modules.pop("markmod", None)


# ---------------------------------------------------------------- hangs and failing policies


def test_a_sub_step_too_small_to_finish_a_step_is_refused(tmp_path: Path) -> None:
    """max_substep = 1e-300 hung step 1 for over ten minutes: now it is refused at validation."""
    with pytest.raises(ScenarioError, match=r"avoidance\.max_substep.*0\.001.*1e-300"):
        load_scenario("paper", ["avoidance.max_substep=1e-300"])
    code, out = _cli("validate", "paper", "--set", "avoidance.max_substep=1e-300", cwd=tmp_path)
    assert code == 2 and "max_substep" in out


def _sleeper(where: Path) -> None:
    (where / "sleeper.py").write_text(
        "import time, pathlib, numpy as np\n"
        "from anisocov.policies.base import Policy\n"
        "class Sleeper(Policy):\n"
        "    name = 'sleeper'\n"
        "    def nominal(self, obs):\n"
        "        if obs.t >= 1.0:\n"
        "            pathlib.Path(__file__).with_name('ASLEEP').write_text('yes')\n"
        "            time.sleep(600)\n"
        "        return np.zeros((len(obs.poses), 2))\n"
        "class Raiser(Policy):\n"
        "    name = 'raiser'\n"
        "    def nominal(self, obs):\n"
        "        if obs.t >= 1.0:\n"
        "            raise RuntimeError('the model server is gone')\n"
        "        return np.zeros((len(obs.poses), 2))\n"
        "class Wrong(Policy):\n"
        "    name = 'wrong'\n"
        "    def nominal(self, obs):\n"
        "        return np.zeros((len(obs.poses), 3 if obs.t >= 1.0 else 2))\n"
    )


def test_sigterm_stops_a_step_that_cannot_finish_with_a_partial_result(tmp_path: Path) -> None:
    """A step that never ends (a policy asleep in it) held a run after SIGTERM, whose handler
    waited for a step boundary: now the step is abandoned after STOP_GRACE_S and the partial
    result written, exit 143, and the message says the run cannot be resumed."""
    _sleeper(tmp_path)
    out = tmp_path / "out"
    env = {**os.environ, "MPLBACKEND": "Agg",
           "PYTHONPATH": os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH"))
                                         if p)}  # fmt: skip
    proc = subprocess.Popen(
        [sys.executable, "-m", "anisocov.cli", "run", "paper", "--set",
         'policy.name="sleeper:Sleeper"', *TINY_ARGS, "--quiet", "--no-figures", "--trust-code",
         "--out", str(out)],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        end = time.monotonic() + 120
        while not (tmp_path / "ASLEEP").exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < end, "the policy never fell asleep"
            time.sleep(0.05)
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - sent
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert took < 15, f"it took {took:.1f} s to stop"
    assert "cannot be resumed" in err and "abandoned" in err, err
    with xr.open_dataset(out / "result.nc", decode_times=False) as ds:
        assert ds.attrs["complete"] in (0, "false", False)
        # the last instant recorded is the last step that ended: t = 1.0 - dt
        assert float(ds["time"].values[-1]) == pytest.approx(0.95)
    assert not (out / CHECKPOINT_NAME).exists()


@pytest.mark.parametrize(
    ("policy", "says"),
    [("Raiser", r"nominal\(\) raised RuntimeError: the model server is gone"),
     ("Wrong", r"nominal\(\) returned float64 of shape \(4, 3\)")],
)  # fmt: skip
def test_a_failing_user_policy_keeps_its_partial_result_and_is_named(
    tmp_path: Path, policy: str, says: str
) -> None:
    """A user policy that raised gave a traceback and no result; a wrong-shape output a
    traceback from the guard kernel that did not name it. Now: one line naming the policy,
    the time and the error, the partial result, exit 1."""
    _sleeper(tmp_path)
    out = tmp_path / "out"
    code, err = _cli("run", "paper", "--set", f'policy.name="sleeper:{policy}"', *TINY_ARGS,
                     "--quiet", "--no-figures", "--trust-code", "--out", str(out),
                     cwd=tmp_path, path=tmp_path)  # fmt: skip
    assert code == 1, err
    assert "Traceback" not in err
    import re

    assert re.search(f"policy 'sleeper:{policy}' at t = 1.000 s: {says}", err), err
    with xr.open_dataset(out / "result.nc", decode_times=False) as ds:
        assert ds.attrs["complete"] in (0, "false", False)


def test_python_api_policy_failure_is_a_simulation_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _sleeper(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    sim = Simulation(load_scenario("paper", [*TINY, 'policy.name="sleeper:Wrong"']),
                     trust_code=True)  # fmt: skip
    with pytest.raises(
        PolicyFailure, match=r"returned float64 of shape \(4, 3\); \(4, 2\) real numbers"
    ):
        sim.run()
    assert sim.step_index == 20  # t = 1.0 s: the steps before are kept
    sys.modules.pop("sleeper", None)


def test_a_run_that_cannot_be_checkpointed_says_so(tmp_path: Path) -> None:
    """A learned run with a 'module:function' model wrote a checkpoint and said "continue with
    --resume", and the resume was refused: now --checkpoint-every is refused up front."""
    _marker_module(tmp_path)
    code, err = _cli("run", "paper", "--set", "policy.name=learned", "--set",
                     'policy.learned.model="markmod:act"', *TINY_ARGS, "--quiet", "--no-figures",
                     "--trust-code", "--checkpoint-every", "1", "--out", "o",
                     cwd=tmp_path, path=tmp_path)  # fmt: skip
    assert code == 2 and "--checkpoint-every" in err and "cannot be checkpointed" in err, err
    assert not (tmp_path / "o").exists()


def test_every_scenario_section_may_be_checkpointed() -> None:
    """A scenario is pickled with its run: every section model of the configuration (what a
    file may hold, whichever keys a scenario uses) is on the allow-list."""
    import inspect

    import anisocov.config.sections as sections
    from anisocov.config.scenario import Scenario

    models = {
        (c.__module__, c.__qualname__)
        for _, c in inspect.getmembers(sections, inspect.isclass)
        if issubclass(c, sections.Section) and c is not sections.Section
    }
    assert len(models) >= 18
    assert models | {(Scenario.__module__, "Scenario")} <= ALLOWED


def test_the_checkpoint_module_resolves_only_what_it_lists() -> None:
    """Every allowed anisocov entry resolves to a class of exactly that module and name."""
    import importlib

    for module, name in sorted(ALLOWED):
        if not module.startswith("anisocov."):
            continue
        obj = importlib.import_module(module)
        for part in name.split("."):
            obj = getattr(obj, part)
        assert isinstance(obj, type) and obj.__module__ == module and obj.__qualname__ == name


# -------------------------------------------------------------------- sweeps and compares


def test_sweep_and_compare_refuse_code_unless_trusted_and_view_imports_none(
    tmp_path: Path,
) -> None:
    """A sweep or compare whose configurations name a module is refused (one line, exit 2,
    nothing written or imported) without --trust-code and runs with it; `anisocov view` of the
    compare directory never imports the module its sweep.json names (it imported it before)."""
    imported = _marker_module(tmp_path)
    quick = [*TINY_ARGS, "--scheduler", "synchronous", "--quiet"]
    cmp = ["compare", "paper", "--policies", "printed,markmod:Straight", "--seeds", "1",
           "--no-figures", *quick]  # fmt: skip
    code, err = _cli(*cmp, "--out", "cmp", cwd=tmp_path, path=tmp_path)
    assert code == 2 and "--trust-code" in err and err.strip().count("\n") == 0, err
    assert not imported.exists() and not (tmp_path / "cmp").exists()
    (tmp_path / "sweep.toml").write_text(
        'base = "paper"\nset = ["domain.cell=0.5", "simulation.duration=1"]\nseeds = [0]\n'
        '[vary]\n"policy.name" = ["printed", "markmod:Straight"]\n'
    )
    swp = ["sweep", "sweep.toml", "--scheduler", "synchronous", "--quiet", "--out", "swp"]
    code, err = _cli(*swp, cwd=tmp_path, path=tmp_path)
    assert code == 2 and "configuration 1: policy.name = 'markmod:Straight'" in err, err
    assert not imported.exists() and not (tmp_path / "swp").exists()
    code, err = _cli(*swp, "--trust-code", cwd=tmp_path, path=tmp_path)
    assert code == 0 and imported.exists(), err
    code, err = _cli(*cmp, "--out", "cmp", "--trust-code", cwd=tmp_path, path=tmp_path)
    assert code == 0, err
    imported.unlink()
    code, err = _cli("view", "cmp", cwd=tmp_path, path=tmp_path)
    assert code == 0 and (tmp_path / "cmp" / "view.html").is_file(), err
    assert not imported.exists()


def test_run_view_of_a_team_too_large_for_a_page_is_refused_before_the_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`run --view` of a team whose smallest replay is over the page limit simulated the whole
    run, wrote result.nc, then failed on the page: now it is refused before the run (the limit
    is lowered here so that the paper's 4 agents stand for 60,000)."""
    import anisocov.view.replay_size as view
    from anisocov.cli import main

    def no_run(*a: object, **k: object) -> None:
        raise AssertionError("the run started")

    monkeypatch.setattr(Simulation, "advance", no_run)
    least = view.page_bytes(4, 2, 6, 0, 30 * 30)
    monkeypatch.setattr(view, "MAX_PAGE_BYTES", least - 1)
    out = tmp_path / "out"
    code = main(
        ["run", "paper", *TINY_ARGS, "--view", "--quiet", "--no-figures", "--out", str(out)]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and "--view: the replay of 4 agents" in err, err
    assert not out.exists()
    monkeypatch.setattr(view, "MAX_PAGE_BYTES", least)  # exactly at the limit: the run goes on
    with pytest.raises(AssertionError, match="the run started"):
        main(["run", "paper", *TINY_ARGS, "--view", "--quiet", "--no-figures", "--out", str(out)])
