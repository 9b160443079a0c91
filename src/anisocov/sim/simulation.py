"""The simulation loop: the only place that holds run state.

A run is a `Setup` (everything derived from the scenario and seed, `setup.py`), an engine that
stores Q and samples footprints (`engine.py`), a policy that turns what the agents know into
nominal controls (`policies/`), perception (`perception.py`), the discrete-time guard
(`safety.py`, `guard_kernel.py`) and a recorder (`recorder.py`). Each step of length dt:

1. the policy's supervisor may move agents at once (Sec. V); their footprints are resampled;
2. the footprint integrals (18) are computed from the level each agent is given, and the
   opening half of the coverage integral (4) of this interval is deposited in the same pass;
3. the policy's nominal controls (law (19) for the paper's policy), held over the step;
4. perception and the policy's reaction (switching, Theorem 2), actuator faults, the common
   speed and turn-rate limits; the state of t is recorded;
5. the unicycle (1) is integrated exactly (arcs) through the guard, in sub-steps of at most
   `avoidance.max_substep` when some agent would move farther (avoidance speeds k_av dt ~
   1.8 m), with perception and reaction recomputed at each sub-step (the nominal controls stay);
6. the footprints at the new poses close the coverage integral of the interval.

Coverage accumulation. Q(t, p) = int_0^t S(q(tau), p) dtau (4) is accumulated with the
trapezoidal rule in time, Q(t_k+1) = Q(t_k) + dt/2 (S(q_k) + S(q_k+1)), on cell centres in space
(midpoint rule); a supervisor jump at t_k ends one interval and starts the next at the new pose.
The trapezoid is second order in dt where S is smooth along the path (error <= dt^2/12 max|S''|
per unit time), first order for the cells the sector boundary crosses during a step.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config.scenario import Scenario
from ..model.control import AVOID_FULL, AVOID_LINEAR, COVERAGE, TRANSIT, Neighbours
from ..model.coverage import initial_error
from ..model.geometry import FloatArray
from ..policies import make_policy, resolve
from ..policies.base import Observation, Percept, Policy, PolicyContext
from ..world.setup import PLACEMENT_RESTARTS, Setup, build_setup, initial_poses, place_obstacles
from .engine import CoverageView, Engine, NetworkMemory, make_engine
from .integrator import Integrator
from .interrupt import STOP_GRACE_S, StepAbandoned, stop_on_signals
from .perception import blind_closing, perceive, seen_poses
from .recorder import Recorder, RunRecord

if TYPE_CHECKING:
    from .result import RunResult


class SimulationError(RuntimeError):
    """A run that cannot go on (a non-finite state); the message names agent, time and term."""


class PolicyFailure(SimulationError):
    """A policy of the user's ("module:Class") raised, or returned controls of the wrong shape;
    the message names the policy, the call, the time and the error."""


def _sum(x: FloatArray) -> float:
    """Sum of all entries of a small array as a Python float (finite iff every entry is,
    unless it overflows; callers then look entry by entry): Python's sum of the entries for
    a few agents, cheaper than the NumPy reduction."""
    if x.size <= 64:
        return float(sum(x.ravel().tolist()))
    return float(x.sum())


_TERMS = {
    COVERAGE: "coverage law (19)",
    AVOID_FULL: "avoidance (22)/(32)",
    AVOID_LINEAR: "avoidance (22)",
    TRANSIT: "transit",
}


class Simulation:
    """One run of a scenario. `run()` steps to the final time and returns a `RunResult`.

    State: poses (N, 3), the controls applied last u, omega, mode (N,), the engine (Q), the
    policy, the recorder and the step index; everything else is in `setup`. A finished run
    says why it ended in `stop_reason`: "duration" (the final time) or "covered" (the covered
    fraction reached `simulation.stop_at_covered`); None while it has not finished.
    """

    stop_reason: str | None = None  # a class default: a checkpoint of before issue 26 has none
    command: str | None = None
    """The command line that made the run, for result.nc's `history` (the CLI sets it through
    the run service); None: a library caller (a class default, as `stop_reason`)."""

    def __init__(
        self,
        scenario: Scenario,
        seed: int | None = None,
        frame_interval: float | None = None,
        trust_code: bool = False,
    ) -> None:
        """frame_interval: also keep Q every this many seconds (for animations; not saved).
        trust_code: the scenario may name code to run (a "module:Class" policy, a learned
        model); without it such a scenario is refused (`policies.UntrustedCode`)."""
        cls = resolve(scenario, trust_code)  # the policy's name becomes its class, once
        self.setup = su = build_setup(scenario, seed, sensor=cls.sensor)
        lp = su.loop
        self.n = su.initial_poses.shape[0]
        self.dt = lp.dt
        self.n_steps = lp.n_steps
        self.poses = su.initial_poses.copy()
        self.u = np.zeros(self.n)
        self.omega = np.zeros(self.n)
        self.mode = np.zeros(self.n, dtype=np.int8)
        # [u, omega] each agent drove in the last (sub-)step; did the guard cut its u (docs/rl.md)
        self.applied = np.zeros((self.n, 2))
        self.guarded = np.zeros(self.n, dtype=bool)
        self.engine: Engine = make_engine(
            lp.kernel,
            su.grid,
            su.sensor,
            self.n,
            lp.c_star,
            own=lp.memory == "own",
            footprints=su.team.coverage_footprints(su.sensor),
            c_star_map=su.c_star_map,
            occlusion=su.occlusion,
            network=None if lp.network is None else (lp.network, su.seed),
        )
        self.memory = CoverageView(self.engine, su.grid)
        self.e0 = initial_error(su.grid, su.c_star_field)
        self.n_domain = int(su.grid.in_domain.sum())
        self.noise_rng = np.random.default_rng([su.seed, 2])
        self.policy: Policy = make_policy(
            cls,
            PolicyContext(su, self.dt, self.n, np.random.default_rng([su.seed, 1]), trust_code),
        )
        mod = type(self.policy).__module__
        self._user_policy = not (mod == "anisocov" or mod.startswith("anisocov."))
        frame_every = max(1, round(frame_interval / self.dt)) if frame_interval is not None else 0
        self.recorder = Recorder(su, self.n, self.engine.name == "numba", frame_every)
        self._all_active = np.ones(self.n, dtype=bool)
        self._all_active.flags.writeable = False
        self._no_integrals = np.zeros((self.n, 3))
        self._no_integrals.flags.writeable = False
        self.integrator = Integrator(su, self.n, self.engine.name == "numba")
        self.step_index = 0
        self.wall_time = 0.0
        self.complete = False
        self.interrupted = False
        self.stop_signal: int | None = None
        self.abandoned_step = False
        self._started = False

    @property
    def q_total(self) -> FloatArray:
        """(ny*nx,) global coverage level Q (row-major over the grid)."""
        return self.engine.q_total

    @property
    def q_own(self) -> FloatArray | None:
        """(N, ny*nx) own levels Q_i in `own` memory mode, else None."""
        return self.engine.q_own

    @property
    def error(self) -> float:
        """Running global error E(t), Eq. (6)."""
        return self.engine.error

    @property
    def n_covered(self) -> int:
        """Number of cells of D with Q >= C*."""
        return self.engine.n_covered

    @property
    def covered_fraction(self) -> float:
        return self.n_covered / self.n_domain

    # ----------------------------------------------------------------- policy and faults

    def _observation(self, integrals: FloatArray) -> Observation:
        t = self.step_index * self.dt
        lp = self.setup.loop
        if lp.freeze_at:
            active = np.array([not lp.frozen(i, t) for i in range(self.n)], dtype=bool)
        else:
            active = self._all_active
        poses = self.poses.view()  # the loop replaces self.poses when agents move
        poses.flags.writeable = False  # a policy reads the state; the loop alone changes it
        applied = self.applied.copy()
        return Observation(t, self.step_index, poses, integrals, active, self.memory, applied)

    def _react(
        self, obs: Observation, nominal: FloatArray, speeds: FloatArray
    ) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """(u, omega, mode) of every agent: perception, the policy's reaction, actuator
        faults (a frozen agent does not move whatever its policy says), the common limits."""
        lp = self.setup.loop
        seen = seen_poses(self.poses, lp.pose_noise_xy, lp.pose_noise_theta, self.noise_rng)
        percept = Percept(seen, self._perceive(seen, speeds), speeds)
        if self._user_policy:
            react = lambda: self.policy.react(obs, nominal, percept)  # noqa: E731
            u, w, m = self._checked("react", react, ("n", "n", "n"))
            u, w, mode = u.astype(float), w.astype(float), m.astype(np.int8)
        else:
            u, w, mode = self.policy.react(obs, nominal, percept)
        if lp.freeze_at:
            for i in np.flatnonzero(~obs.active).tolist():
                u[i], w[i], mode[i] = 0.0, 0.0, COVERAGE
        self._check_finite(u, w, mode)  # before the limits, which would hide an infinity
        if lp.max_speed_each is not None:  # a mixed team: each agent its own (docs/mixed.md)
            self.recorder.limited(speed=bool(np.any(np.abs(u) > lp.max_speed_each)))
            u = np.clip(u, -lp.max_speed_each, lp.max_speed_each)
        elif lp.max_speed is not None:
            self.recorder.limited(speed=bool(np.any(np.abs(u) > lp.max_speed)))
            u = np.clip(u, -lp.max_speed, lp.max_speed)
        if lp.max_turn_rate_each is not None:
            self.recorder.limited(turn=bool(np.any(np.abs(w) > lp.max_turn_rate_each)))
            w = np.clip(w, -lp.max_turn_rate_each, lp.max_turn_rate_each)
        elif lp.max_turn_rate is not None:
            self.recorder.limited(turn=bool(np.any(np.abs(w) > lp.max_turn_rate)))
            w = np.clip(w, -lp.max_turn_rate, lp.max_turn_rate)
        return u, w, mode

    _perceived: tuple[tuple[bytes, bytes], dict[int, Neighbours]] | None = None
    """the inputs' bits of the last `perceive` and its answer (a class default: a checkpoint
    of before issue 27 has none)"""

    def __getstate__(self) -> dict[str, Any]:
        """The state a checkpoint holds: all but the perception memo (a cache, rebuilt on the
        first (sub-)step after resuming: the same answers)."""
        state = self.__dict__.copy()
        state.pop("_perceived", None)
        return state

    def _perceive(self, seen: FloatArray, speeds: FloatArray) -> dict[int, Neighbours]:
        """`perception.perceive(seen, speeds, setup)`, or its last answer where seen (N, 3) and
        speeds (N,) have the bits of its last inputs (a team at rest perceives the same every
        step; issue 27): perceive is a function of them and of the fixed setup. A policy of
        the user's is always given a fresh answer; the built-in ones only read it (a shallow
        copy of the dict, whose `Neighbours` hold read-only arrays)."""
        if self._user_policy:
            return perceive(seen, speeds, self.setup)
        key = (seen.tobytes(), speeds.tobytes())
        last = self._perceived
        if last is None or last[0] != key:
            last = self._perceived = (key, perceive(seen, speeds, self.setup))
        return dict(last[1])

    def _checked(self, call: str, fn: Callable[[], Any], shapes: tuple[str, ...]) -> list[Any]:
        """A user policy's `call`: its exception, or an output that is not real numbers of the
        shapes (`"n2"`: (N, 2), `"n"`: (N,)), becomes a PolicyFailure naming the policy (the run
        then keeps its partial result)."""
        t = f"policy '{self.setup.policy}' at t = {self.step_index * self.dt:.3f} s: {call}()"
        try:
            out = fn()
            arrays = [np.asarray(a) for a in (out if len(shapes) > 1 else [out])]
        except Exception as err:
            raise PolicyFailure(f"{t} raised {type(err).__name__}: {err}") from err
        if len(arrays) != len(shapes):
            raise PolicyFailure(f"{t} returned {len(arrays)} values, not {len(shapes)}")
        for a, want in zip(arrays, shapes, strict=True):
            shape = (self.n, 2) if want == "n2" else (self.n,)
            if a.shape != shape or a.dtype.kind not in "biuf":
                raise PolicyFailure(f"{t} returned {a.dtype} of shape {a.shape}; {shape} real "
                                    "numbers are needed")  # fmt: skip
        return arrays

    def _check_finite(self, u: FloatArray, w: FloatArray, mode: np.ndarray) -> None:
        if math.isfinite(_sum(u) + _sum(w)):
            return  # a finite sum means every entry is finite; otherwise look entry by entry
        t = self.step_index * self.dt
        for name, arr in (("u", u), ("omega", w)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                i = int(bad[0])
                paper = self.setup.policy in ("paper", "printed")
                term = _TERMS.get(int(mode[i])) if paper else None
                raise SimulationError(
                    f"agent {i} at t = {t:.3f} s: {name} became {arr[i]} in the "
                    f"{term or f'policy {self.setup.policy}'}"
                )

    def _supervise(self) -> None:
        """The policy's centralised layer; jumps move agents at once (their samples anew)."""
        if not self.policy.supervises(self.step_index):
            return  # the policy would return None and change nothing
        self.memory.resyncs = True
        try:
            act = self.policy.supervise(self._observation(self._no_integrals))
        except Exception as err:
            if not self._user_policy:
                raise
            t = self.step_index * self.dt
            raise PolicyFailure(f"policy '{self.setup.policy}' at t = {t:.3f} s: supervise() "
                                f"raised {type(err).__name__}: {err}") from err  # fmt: skip
        finally:
            self.memory.resyncs = False
        if act is None:
            return
        jumped = sorted(act.jumps)
        dist = [float(np.hypot(*(act.jumps[i][:2] - self.poses[i, :2]))) for i in jumped]
        self.recorder.activation(self.step_index * self.dt, jumped, dist)
        for i in jumped:
            self.poses[i] = act.jumps[i]
        if jumped:
            self.engine.sample(self.poses, jumped)

    # ------------------------------------------------------------------------ integration

    def _reach(self, u: FloatArray, w: FloatArray) -> float:
        """Largest speed any agent can actually use this step (`Integrator.reach`)."""
        return self.integrator.reach(self.poses, u, w, self.dt)

    def _move(self, u: FloatArray, w: FloatArray, h_: float) -> None:
        """Integrate one (sub-)step of (1), through the discrete-time guard when it is on."""
        self.poses, self.applied = self.integrator.move(
            self.poses, u, w, h_, self.recorder, self.guarded
        )

    # ------------------------------------------------------------------------- stepping

    def step(self) -> None:
        """Advance one dt from step_index; the engine holds S_i at the current poses and Q
        with the previous interval closed."""
        dt, rec, lp = self.dt, self.recorder, self.setup.loop
        rec.begin_step()  # a step counts once however many sub-steps it has
        self.guarded = np.zeros(self.n, dtype=bool)
        mem = self.engine.memory
        if isinstance(mem, NetworkMemory):  # messages sent and due at t (docs/network.md)
            mem.exchange(self.step_index, self.step_index * dt, self.poses)
        self._supervise()
        # (18) from Q(t), and the opening half of the trapezoid Q += dt/2 S(t) in the same pass
        # over Q; its change of E is committed after the record of t
        a, after_open = self.engine.integrals_then_deposit(self.poses[:, 2], 0.5 * dt)
        obs = self._observation(a)
        if self._user_policy:
            nominal = self._checked("nominal", lambda: self.policy.nominal(obs), ("n2",))[0]
        else:
            nominal = self.policy.nominal(obs)
        u, w, mode = self._react(obs, nominal, self.u)
        if np.count_nonzero(mode) and np.count_nonzero(self.mode):  # else all cover (or did)
            avoiding = (mode == AVOID_FULL) | (mode == AVOID_LINEAR)
            was = (self.mode == AVOID_FULL) | (self.mode == AVOID_LINEAR)
            rec.sign_flips(int((avoiding & was & (np.sign(u) * np.sign(self.u) < 0)).sum()))
        self.u, self.omega, self.mode = u, w, mode
        if self.step_index % lp.record_every == 0:
            self._record()
        self.engine.commit(after_open)
        start_poses = self.poses.copy()
        n_sub = max(1, math.ceil(self._reach(u, w) * dt / lp.max_substep))
        for sub in range(n_sub):
            if sub > 0:
                u, w, _ = self._react(obs, nominal, u)
            self._move(u, w, dt / n_sub)
        finite, moved_any, moved = self.integrator.moved(start_poses, self.poses)
        if not finite:
            i = int(np.flatnonzero(~np.all(np.isfinite(self.poses), axis=1))[0])
            raise SimulationError(
                f"agent {i} at t = {self.step_index * dt:.3f} s: pose became {self.poses[i]} "
                "in the unicycle integration (1)"
            )
        rec.end_step(moved_any and self._blind_closing(start_poses))
        self.step_index += 1
        if moved.size:  # an agent that did not move keeps its footprint sample
            self.engine.sample(self.poses, None if moved.size == self.n else moved.tolist())
        self.engine.deposit(0.5 * dt)
        self._observe()

    def _blind_closing(self, start_poses: FloatArray) -> bool:
        """`perception.blind_closing` from start_poses to the poses now (a step that moved)."""
        team = None if self.setup.team.uniform_sensor else self.setup.team
        return blind_closing(start_poses, self.poses, self.setup.footprint, team)

    def _record(self) -> None:
        eng = self.engine  # E/E0 and the covered fraction as the properties give them
        self.recorder.record(
            self.step_index * self.dt, self.poses, self.u, self.omega, self.mode,
            eng.error / self.e0, eng.n_covered / self.n_domain,
        )  # fmt: skip

    def _observe(self) -> None:
        # only on the steps the recorder keeps something: reading Q or E makes the engine's
        # pending closing deposit at once, instead of in the next opening pass (engine.py)
        if self.recorder.observes(self.step_index):
            self.recorder.observe(
                self.step_index, self.q_total, self.error / self.e0, self.covered_fraction
            )

    def _start(self) -> None:
        """Account for the initial state and sample the first footprints (once per run)."""
        self.recorder.start(self.poses)
        self.engine.sample(self.poses)
        self._observe()
        self._started = True

    def record(self) -> RunRecord:
        """The run's record so far (what a `RunResult` is built from)."""
        rec = self.recorder
        return RunRecord(
            self.setup, rec.trace, rec.safety, rec.motion, self.q_total.copy(), self.n,
            self.step_index, self.dt, self.complete, self.wall_time, self.error, self.e0,
            self.n_covered, self.n_domain, self.engine.name, rec.frames, rec.frame_times,
            stop_reason=self.stop_reason if self.complete else None, command=self.command,
            network=mem.counters() if isinstance(mem := self.engine.memory, NetworkMemory)
            else None,
        )  # fmt: skip

    def run(
        self,
        progress: Callable[[Simulation], None] | None = None,
        every: int = 200,
        checkpoint: Callable[[Simulation], None] | None = None,
        checkpoint_every: float | None = None,
    ) -> RunResult:
        """`advance`, then the result (`RunResult.from_record(self.record())`)."""
        self.advance(progress, every, checkpoint, checkpoint_every)
        return self.partial_result()

    def advance(
        self,
        progress: Callable[[Simulation], None] | None = None,
        every: int = 200,
        checkpoint: Callable[[Simulation], None] | None = None,
        checkpoint_every: float | None = None,
    ) -> None:
        """Step to the final time (or on from where a resumed run stopped); `record()` then
        holds the run (`anisocov run` hands it to a worker process, which builds the dataset).

        progress(sim) is called every `every` steps; checkpoint(sim) every `checkpoint_every`
        simulated seconds. Ctrl-C (SIGINT) or SIGTERM stops the run at the next step boundary,
        so the state stays consistent: the result then has complete = False and `stop_signal`
        says which signal (a second signal interrupts at once). A step that has not ended
        `STOP_GRACE_S` after the signal is abandoned (`abandoned_step` = True): the state is
        then the one inside that step, which a checkpoint may not hold. `wall_time` sums all
        segments of a resumed run. A non-finite state raises SimulationError after recording
        `failure`.
        """
        start = _time.perf_counter()
        if not self._started:
            self._start()
        ck_steps = (
            max(1, round(checkpoint_every / self.dt)) if checkpoint and checkpoint_every else 0
        )
        self.interrupted = False
        with stop_on_signals() as stop:
            try:
                while (
                    self.step_index < self.n_steps
                    and not stop.requested
                    and not self._covered_enough()
                ):
                    stop.in_step = True
                    self.step()
                    stop.in_step = False
                    if progress is not None and self.step_index % every == 0:
                        progress(self)
                    if ck_steps and self.step_index % ck_steps == 0 and checkpoint is not None:
                        now = _time.perf_counter()  # the checkpoint holds the time so far
                        self.wall_time += now - start
                        start = now
                        checkpoint(self)
            except StepAbandoned:
                self.abandoned_step = True
            finally:
                self.wall_time += _time.perf_counter() - start
            self.interrupted = stop.requested
            self.stop_signal = stop.signum
        covered = self._covered_enough()
        if self.step_index >= self.n_steps or (covered and not self.complete):
            self.u = np.zeros(self.n)
            self.omega = np.zeros(self.n)
            self.engine.resync()
            self._record()
            self.complete = True
            self.stop_reason = "covered" if covered else "duration"
        if progress is not None:
            progress(self)

    def _covered_enough(self) -> bool:
        """Has the covered fraction reached `simulation.stop_at_covered` (never when unset:
        then nothing is read, and the run is the full-duration one bit for bit)?"""
        f = self.setup.loop.stop_at_covered
        return f is not None and self.covered_fraction >= f

    def partial_result(self) -> RunResult:
        """The result so far (complete = False unless the run has finished)."""
        from .result import RunResult  # here: xarray costs a run that hands its record on

        return RunResult.from_record(self.record())


__all__ = [
    "PLACEMENT_RESTARTS",
    "STOP_GRACE_S",
    "PolicyFailure",
    "Setup",
    "Simulation",
    "SimulationError",
    "build_setup",
    "initial_poses",
    "place_obstacles",
]
