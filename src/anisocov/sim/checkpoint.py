"""Checkpoints: the whole state of a run at a step boundary, to resume it later.

A checkpoint holds the `Simulation` object (scenario, poses, coverage levels, the record so far,
the supervisor's state and the random generator) and the run's command-line options, written
atomically next to the results. Resuming continues the same run: the result equals that of an
uninterrupted run (tests/test_checkpoint.py).

File layout (format 6; format 5 held a scenario without `simulation.stop_at_covered`, which
cannot read back as the scenario it was (issue 26); format 4 named the state's classes by the
modules they had before the package was cut into subpackages, format 3 let any class of
anisocov's modules through,
format 2 held the loop before its split into setup, policy and recorder; all are refused), all
integers big-endian:

    MAGIC (20 bytes) | format (u32) | header length (u32) | header (UTF-8 JSON) | payload | digest

header: anisocov_version, scenario_sha256 (of the scenario's TOML text), payload_bytes, step,
t, options. payload: the Simulation as a pickle. digest: SHA-256 (32 bytes) of everything
before it. A file is refused (CheckpointError) unless the digest matches, so a flipped bit or a
truncation anywhere is found before anything is unpickled; then the format, the anisocov
version and the scenario hash must match.

Why pickle, and why it cannot name code: the state is the loop, its policy and its recorder,
with NumPy generators and engine buffers, and pickle stores them exactly with no second
description of the state to keep in step with the loop. But a pickle names the callables it
calls, so the unpickler admits exactly the (module, qualified name) pairs in `ALLOWED`: the
classes of the state (each checked, after it is resolved, to be that very class, defined in
that module under that name) and NumPy's few array and generator constructors. Nothing else
resolves: not a dotted name through an admitted module (`("anisocov.view.render",
"subprocess.Popen")`), not a function of anisocov. The digest has no key, so anyone can
recompute it; it detects damage, not forgery, and the allow-list is what refuses code.

After unpickling, the scenario inside must be one that `load_scenario` accepts (validated
again from its TOML, limits included) and may not name code to run (a user policy, a learned
model: `policies.named_code`). Such a run is therefore not checkpointed (`encode_checkpoint`
refuses it): a resumed run never imports a module a file names.
"""

from __future__ import annotations

import hashlib
import io
import json
import pickle
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._version import __version__
from ..io.atomic import write_atomic
from .simulation import Simulation

CHECKPOINT_NAME = "checkpoint.pkl"
MAGIC = b"ANISOCOV-CHECKPOINT\n"
FORMAT = 6
_DIGEST = 32  # SHA-256 bytes
_FIXED = struct.Struct(">II")  # format, header length

_STATE_CLASSES = {
    "anisocov.model.avoidance": ("AvoidanceParams",),
    "anisocov.model.control": ("ControlGains",),
    "anisocov.model.coverage": ("FootprintSample", "Grid"),
    "anisocov.sim.engine.base": ("CoverageView", "SharedMemory"),
    "anisocov.sim.engine.numba_engine": ("CompiledNetworkMemory", "NumbaEngine", "TiledOwnMemory"),
    "anisocov.sim.engine.numpy_engine": ("DenseNetworkMemory", "DenseOwnMemory", "NumpyEngine"),
    "anisocov.sim.integrator": ("Integrator",),
    "anisocov.model.occlusion": ("Occluders", "Occlusion"),
    "anisocov.model.safety": ("GuardDomain",),
    "anisocov.policies.base": ("PolicyContext",),
    "anisocov.policies.boustrophedon": ("Path", "SwathPlan"),
    "anisocov.config.policy_options": (
        "CvtOptions", "IsotropicOptions", "LawnmowerOptions", "OursOptions", "RandomOptions",
    ),
    "anisocov.policies.cvt": ("CvtPolicy",),
    "anisocov.policies.isotropic": ("IsotropicPolicy", "_Pursuit"),
    "anisocov.policies.lawnmower": ("AgentState", "LawnmowerPolicy"),
    "anisocov.policies.ours": ("Candidates", "OursPolicy"),
    "anisocov.policies.paper": ("PaperPolicy", "PrintedPolicy"),
    "anisocov.policies.random_walk": ("RandomPolicy",),
    "anisocov.sim.recorder": ("Motion", "Recorder", "Safety", "Trace"),
    "anisocov.config.scenario": ("Scenario",),
    "anisocov.config.sections": (
        "AgentGroup", "AgentsConfig", "AvoidanceConfig", "CoverageConfig", "DomainConfig",
        "FaultsConfig", "FreezeFault", "LimitsConfig", "NetworkConfig", "Obstacle",
        "ObstaclesConfig", "OcclusionConfig", "PolicyConfig", "PriorityConfig", "PriorityPreset",
        "SafetyConfig", "SensingConfig", "SimulationConfig", "SupervisorConfig",
    ),
    "anisocov.model.sensing": ("Footprint",),
    "anisocov.model.sensing_disc": ("DiscFootprint",),
    "anisocov.world.network": ("NetworkSpec",),
    "anisocov.world.setup": ("LoopParams", "Setup"),
    "anisocov.model.shapes": ("Shapes",),
    "anisocov.sim.simulation": ("Simulation",),
    "anisocov.model.supervisor": ("WaypointRules",),
    "anisocov.world.team": ("Team",),
}  # fmt: skip
"""The classes a simulation's state is made of, module -> qualified names (the built-in
policies' too; tests/test_code_trust.py checkpoints every one and fails on a class
missing here)."""

_NUMPY = {
    ("numpy", "dtype"),
    ("numpy", "ndarray"),
    ("numpy._core.numeric", "_frombuffer"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy.random._pcg64", "PCG64"),
    ("numpy.random._pickle", "__bit_generator_ctor"),
    ("numpy.random._pickle", "__generator_ctor"),
    ("numpy.random.bit_generator", "SeedSequence"),
    ("numpy.random.bit_generator", "__pyx_unpickle_SeedSequence"),
    ("collections", "defaultdict"),
    ("collections", "OrderedDict"),
    ("builtins", "set"),
    ("builtins", "frozenset"),
    ("builtins", "complex"),
    ("builtins", "slice"),
    ("builtins", "range"),
}
"""NumPy's array, dtype and generator constructors and a few built-in containers."""

ALLOWED: frozenset[tuple[str, str]] = frozenset(
    {(mod, name) for mod, names in _STATE_CLASSES.items() for name in names} | _NUMPY
)
"""Every (module, qualified name) a checkpoint may name; nothing else is resolved."""


class CheckpointError(ValueError):
    """A checkpoint that cannot be read; the message says why."""


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint: the run to continue and the options it was started with."""

    simulation: Simulation
    options: dict[str, Any] = field(default_factory=dict)


def scenario_digest(sim: Simulation) -> str:
    """SHA-256 of the run's scenario as TOML text (the scenario hash of the header)."""
    return hashlib.sha256(sim.setup.scenario.to_toml().encode("utf-8")).hexdigest()


def encode_checkpoint(sim: Simulation, options: dict[str, Any] | None = None) -> bytes:
    """The bytes of a checkpoint file for `sim` (layout in the module docstring)."""
    _check_policy(sim)
    payload = pickle.dumps(sim, protocol=5)
    header = json.dumps(
        {
            "anisocov_version": __version__,
            "scenario_sha256": scenario_digest(sim),
            "payload_bytes": len(payload),
            "step": sim.step_index,
            "t": sim.step_index * sim.dt,
            "options": options or {},
        },
        sort_keys=True,
    ).encode("utf-8")
    body = MAGIC + _FIXED.pack(FORMAT, len(header)) + header + payload
    return body + hashlib.sha256(body).digest()


def _check_policy(sim: Simulation) -> None:
    from ..policies import named_code

    mod = type(sim.policy).__module__
    if not (mod == "anisocov" or mod.startswith("anisocov.")):
        raise CheckpointError(
            f"policy {sim.setup.policy!r} lives outside the anisocov package ({mod}); "
            "checkpoints admit only anisocov's classes, so this run cannot be checkpointed"
        )
    code = named_code(sim.setup.scenario)
    if code:
        raise CheckpointError(
            f"{code[0]}; a checkpoint may not name code to run, so this run cannot be checkpointed"
        )


def checkpointable(sim: Simulation) -> str | None:
    """None when `sim` can be checkpointed, else the reason it cannot (one line)."""
    try:
        _check_policy(sim)
    except CheckpointError as err:
        return str(err)
    return None


def save_checkpoint(
    sim: Simulation, outdir: str | Path, options: dict[str, Any] | None = None
) -> Path:
    """Write outdir/checkpoint.pkl atomically (`io.atomic.write_atomic`: temporary file, fsync,
    rename, fsync of the directory; the mode of an ordinary file).

    options: JSON-able run options to remember (the CLI keeps --no-figures and the like)."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / CHECKPOINT_NAME
    data = encode_checkpoint(sim, options)
    write_atomic(path, data)
    return path


class _Unpickler(pickle.Unpickler):
    """Resolves exactly the (module, qualified name) pairs in ALLOWED; nothing else."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) not in ALLOWED:
            raise pickle.UnpicklingError(f"a checkpoint may not name {module}.{name}")
        obj = super().find_class(module, name)
        if module.startswith("anisocov.") and not (
            isinstance(obj, type) and obj.__module__ == module and obj.__qualname__ == name
        ):  # resolved to something else than the class of that name: refuse it
            raise pickle.UnpicklingError(f"a checkpoint may not name {module}.{name}")
        return obj


def decode_checkpoint(data: bytes, where: str = "checkpoint") -> Checkpoint:
    """The checkpoint in `data`; CheckpointError (naming `where`) unless it is intact and ours."""
    bad = f"{where} is not a readable anisocov checkpoint"
    head = len(MAGIC) + _FIXED.size
    if not data.startswith(MAGIC):
        raise CheckpointError(f"{bad}: no anisocov checkpoint header (format {FORMAT})")
    if len(data) < head + _DIGEST:
        raise CheckpointError(f"{bad}: truncated ({len(data)} bytes)")
    body, digest = data[:-_DIGEST], data[-_DIGEST:]
    if hashlib.sha256(body).digest() != digest:
        raise CheckpointError(f"{bad}: damaged (checksum mismatch)")
    fmt, n_header = _FIXED.unpack_from(data, len(MAGIC))
    if fmt != FORMAT:
        raise CheckpointError(f"{bad}: format {fmt}, this anisocov reads format {FORMAT}")
    try:
        header = json.loads(body[head : head + n_header].decode("utf-8"))
        payload = body[head + n_header :]
        version = header["anisocov_version"]
        expected_hash = header["scenario_sha256"]
        options = header["options"]
        ok = len(payload) == header["payload_bytes"] and isinstance(options, dict)
    except (ValueError, KeyError, TypeError) as err:
        raise CheckpointError(f"{bad}: bad header ({err})") from None
    if not ok:
        raise CheckpointError(f"{bad}: payload length does not match the header")
    if version != __version__:
        raise CheckpointError(f"{where} was written by anisocov {version}; this is {__version__}")
    try:
        sim = _Unpickler(io.BytesIO(payload)).load()
    except Exception as err:  # an intact file of another build: say so, do not trace back
        raise CheckpointError(f"{bad}: {type(err).__name__}: {err}") from None
    if not isinstance(sim, Simulation):
        raise CheckpointError(f"{bad}: it holds a {type(sim).__name__}, not a Simulation")
    if scenario_digest(sim) != expected_hash:
        raise CheckpointError(f"{bad}: its scenario does not match the scenario hash")
    _check_scenario(sim, bad)
    return Checkpoint(sim, options)


def _check_scenario(sim: Simulation, bad: str) -> None:
    """The checkpoint's scenario must pass `load_scenario` as a file would (a pickle restores a
    model without validating it) and may not name code to run."""
    from ..config.loading import scenario_from_dict, tomllib
    from ..policies import named_code

    scn = sim.setup.scenario
    try:
        again = scenario_from_dict(tomllib.loads(scn.to_toml()))
    except (ValueError, TypeError, ArithmeticError) as err:  # ScenarioError is a ValueError
        raise CheckpointError(f"{bad}: its scenario is not valid: {err}") from None
    if again != scn:
        raise CheckpointError(f"{bad}: its scenario does not read back as written")
    code = named_code(scn)
    if code:
        raise CheckpointError(f"{bad}: its scenario names code to run ({code[0]})")


def read_checkpoint(outdir: str | Path) -> Checkpoint:
    """The checkpoint in outdir/checkpoint.pkl: the Simulation and the options saved with it."""
    path = Path(outdir) / CHECKPOINT_NAME
    if not path.is_file():
        raise CheckpointError(f"no checkpoint in {outdir} (expected {path})")
    try:
        data = path.read_bytes()
    except OSError as err:
        raise CheckpointError(f"{path} cannot be read: {err.strerror or err}") from None
    return decode_checkpoint(data, str(path))


def load_checkpoint(outdir: str | Path) -> Simulation:
    """The Simulation saved in outdir/checkpoint.pkl, ready to `run()` on."""
    return read_checkpoint(outdir).simulation


__all__ = [
    "ALLOWED",
    "CHECKPOINT_NAME",
    "Checkpoint",
    "CheckpointError",
    "checkpointable",
    "load_checkpoint",
    "read_checkpoint",
    "save_checkpoint",
]
