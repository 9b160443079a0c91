"""Reproduce the shipped learned policy (issue 30): DAgger of an expert, in the loop, from a seed.

    python benchmarks/train_learned.py --expert ours --seed 0 --out out/learned [--ship]

needs JAX and optax (`pip install 'anisocov[rl]'`); inference of the result needs nothing
extra (`policies.learned_net`, a NumPy forward pass).

**Where the expert's labels come from.** The learner runs *in the simulation loop*
(`sim.Simulation`), hosted by `DaggerPolicy`, a wrapper that holds both the expert (`ours`, or
the paper's law) and the current network. At every step it builds the learner's decentralised
input (`learned_net.net_inputs`: the agent's own memory windows, its neighbours within R, its
own last controls, nothing else), asks the expert what it would do from the full state it reads
(the expert may see more: `ours` reads its memory over the whole map and, under shared memory,
every pose), stores (input, expert action) for every agent, and applies the expert's controls
with probability beta_k (per step, the whole team) or else the learner's (DAgger, Ross et al.
2011: beta_0 = 1, i.e. behaviour cloning, then beta_k = beta_decay^k). So the labels are the
expert's actions at the states the learner visits, and the loop applies the same limits and the
guard as in `anisocov run`. The `ours` expert replans every step (`policy.ours.replan = dt`) so
that its label is a function of the state, not of a choice held from an earlier one.

**The network.** One network for every agent (parameter sharing), an MLP with two ReLU layers,
trained by cross-entropy to pick the expert's row of an action table (`ours`: its own
candidate set `ours.candidate_controls` in units of (u_max, w_max), plus (0, 0); the paper's
law: the nearest of a 9 x 9 grid of normalised controls). Adam (optax), the whole aggregated
data set each iteration. After each iteration the learner alone (`policy.name = "learned"`
with the iteration's weights) is run on held-out seeds (10_000 + k, never a compare seed); the
weights of the iteration with the best median T(99 %) are kept (ties: the later). The learning
curve (`curve.png`, `curve.csv`) shows that median per iteration.

Writes under --out: `dagger_<expert>.npz` (the weights), `curve.csv`, `curve.png`,
`fixture.npz` (a few inputs and their logits computed by JAX, for tests/test_learned.py);
`--ship` also copies the weights into `src/anisocov/policies/models/` and the fixture into
`tests/data/`.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import itertools

import numpy as np

from anisocov.config.loading import load_scenario
from anisocov.policies.base import Policy
from anisocov.policies.learned_net import LearnedNet, net_inputs, save_net
from anisocov.policies.observation import action_bounds, agent_levels
from anisocov.policies.ours import candidate_controls
from anisocov.sim.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
WINDOW = (8, 1.0 / 8.0, 6, 1.0 / 3.0, 4)  # fine +-R at R/8, coarse +-2R at R/3, K = 4
GOAL = True  # + the nearest uncovered cell of the agent's own memory (learned_net.goal_rows)
SQUARE20 = ["domain.width=20", "domain.height=20"]
"""The 20 m square, in the training mix from round two of issue 30 (on it the last patches lie
beyond the coarse window, where only the goal rows tell an agent where to go)."""


def action_table(expert: str) -> np.ndarray:
    """(A, 2) normalised controls the network chooses from."""
    if expert == "ours":
        return np.vstack([candidate_controls(1.0, 1.0, 7), [[0.0, 0.0]]])
    g = np.linspace(-1.0, 1.0, 9)
    return np.array([(u, w) for u in g for w in g])


class DaggerPolicy(Policy):
    """The expert and the learner in one loop (module docstring); records (input, label)."""

    name = "dagger"

    def __init__(self, expert: Policy, net: LearnedNet | None, beta: float, rng: Any,
                 table: np.ndarray, keep_every: int) -> None:  # fmt: skip
        super().__init__(expert.ctx)
        self.expert, self.net, self.beta, self.rng = expert, net, beta, rng
        self.table, self.keep_every = table, keep_every
        su = expert.ctx.setup
        self.limits = np.asarray(action_bounds(su.scenario), dtype=float)
        self.xs: list[np.ndarray] = []
        self.ys: list[np.ndarray] = []
        self.x = np.zeros(0)
        self.step = -1
        self.use_expert = True
        self.held: np.ndarray | None = None
        self.every = 1 if net is None else max(1, round(net.hold / expert.ctx.dt))

    def supervise(self, obs: Any) -> Any:
        su, n = self.ctx.setup, self.ctx.n
        level = agent_levels(obs.memory, n)
        ref = self.net if self.net is not None else _shape_net(self.table)
        self.x = net_inputs(ref, np.asarray(obs.poses), level, su.c_star_field, su.grid,
                            su.team.radius)  # fmt: skip
        self.use_expert = self.net is None or bool(self.rng.random() < self.beta)
        return self.expert.supervise(obs) if self.use_expert else None

    def nominal(self, obs: Any) -> Any:
        self.step = -1
        if hasattr(self.expert, "turning"):  # `ours`: its fresh choice from this state
            # (its blocked check compares the pose with its own last choice, which the learner
            # did not follow: it would find itself blocked at every learner step)
            self.expert.last = [None] * self.ctx.n
            self.expert.turning[:] = -np.inf
        return self.expert.nominal(obs)

    def react(self, obs: Any, nominal: Any, percept: Any) -> Any:
        u, w, mode = self.expert.react(obs, nominal, percept)
        if self.step != obs.step:  # the first (sub-)step: the label
            self.step = obs.step
            if obs.step % self.keep_every == 0:
                a = np.clip(np.column_stack([u, w]) / self.limits, -1.0, 1.0)
                d = ((a[:, None, :] - self.table[None]) ** 2).sum(-1)
                self.xs.append(self.x.astype(np.float16))
                self.ys.append(np.argmin(d, axis=1).astype(np.int16))
        if self.use_expert:
            return u, w, mode
        assert self.net is not None
        if obs.step % self.every == 0 or self.held is None:  # as LearnedPolicy holds it
            self.held = self.net.act(self.x) * self.limits
        return Policy.react(self, obs, self.held, percept)


def _shape_net(table: np.ndarray) -> LearnedNet:
    """A weightless stand-in giving `net_inputs` the window of WINDOW and the goal rows."""
    return LearnedNet(WINDOW, table, (), (), goal=GOAL)


def episode(scenario: str, sets: list[str], seed: int, expert: str, net: LearnedNet | None,
            beta: float, rng: Any, table: np.ndarray, duration: float,
            keep_every: int) -> tuple[np.ndarray, np.ndarray, float]:  # fmt: skip
    """One run of the DAgger loop: (inputs, labels, covered fraction at the end)."""
    extra = [f"simulation.duration={duration}", f"policy.name={expert}", "supervisor.enabled=false"]
    if expert == "ours":
        extra.append("policy.ours.replan=0.05")
    scn = load_scenario(scenario, [*sets, *extra])
    sim = Simulation(scn, seed=seed)
    wrap = DaggerPolicy(sim.policy, net, beta, rng, table, keep_every)
    sim.policy = wrap
    sim._user_policy = False  # the wrapper is this script's own code
    while sim.step_index < sim.n_steps and sim.covered_fraction < 0.99:
        sim.step()
    return np.concatenate(wrap.xs), np.concatenate(wrap.ys), sim.covered_fraction


def evaluate(weights: Path, seeds: list[int], duration: float) -> list[float]:
    """T(99 %) [s] of the learner alone (`policy.name = learned` with `weights`) per seed,
    inf when not reached within `duration`."""
    scn = load_scenario("paper", [f"simulation.duration={duration}", "policy.name=learned",
                                  f"policy.learned.model={weights}"])  # fmt: skip
    out = []
    for s in seeds:
        sim = Simulation(scn, seed=s)
        while sim.step_index < sim.n_steps and sim.covered_fraction < 0.99:
            sim.step()
        out.append(sim.step_index * sim.dt if sim.covered_fraction >= 0.99 else float("inf"))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--expert", choices=["ours", "paper"], default="ours")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iters", type=int, default=6, help="DAgger iterations (the first: BC)")
    ap.add_argument("--episodes", type=int, default=4, help="episodes per iteration")
    ap.add_argument("--beta-decay", type=float, default=0.5)
    ap.add_argument("--duration", type=float, default=60.0, help="episode cap [s]")
    ap.add_argument("--eval-seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=1500, help="Adam steps per iteration")
    ap.add_argument("--hidden", type=int, default=64)
    ap.add_argument("--hold", type=float, default=0.25, help="[s] the learner holds a choice")
    ap.add_argument("--out", type=Path, default=Path("out/learned"))
    ap.add_argument("--ship", action="store_true", help="copy into the package and tests/data")
    args = ap.parse_args()
    try:
        import jax
        import jax.numpy as jnp
        import optax
    except ImportError:
        print("train_learned.py needs JAX and optax: pip install 'anisocov[rl]'", file=sys.stderr)
        return 2
    jax.config.update("jax_platforms", "cpu")
    t_start = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    table = action_table(args.expert)
    rng = np.random.default_rng(args.seed)
    key = jax.random.PRNGKey(args.seed)
    n_in = _shape_net(table).n_inputs
    sizes = [n_in, args.hidden, args.hidden, len(table)]
    params = []
    for a, b in itertools.pairwise(sizes):
        key, sub = jax.random.split(key)
        params.append((jax.random.normal(sub, (a, b)) * np.sqrt(2.0 / a), jnp.zeros(b)))
    opt = optax.adam(1e-3)
    state = opt.init(params)

    def forward(p: Any, x: Any) -> Any:
        h = x
        for i, (w, b) in enumerate(p):
            h = h @ w + b
            if i < len(p) - 1:
                h = jax.nn.relu(h)
        return h

    @jax.jit
    def update(p: Any, s: Any, x: Any, y: Any) -> Any:
        def loss(q: Any) -> Any:
            return optax.softmax_cross_entropy_with_integer_labels(forward(q, x), y).mean()

        val, g = jax.value_and_grad(loss)(p)
        upd, s = opt.update(g, s, p)
        return optax.apply_updates(p, upd), s, val

    def as_net(p: Any) -> LearnedNet:
        ws = tuple(np.asarray(w, np.float32) for w, _ in p)
        bs = tuple(np.asarray(b, np.float32) for _, b in p)
        return LearnedNet(WINDOW, table, ws, bs, args.expert, args.hold, GOAL)

    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    rows = ["iteration,beta,samples,loss,accuracy,eval_t99_median,eval_t99,wall_s"]
    net: LearnedNet | None = None
    best: tuple[float, int] = (float("inf"), -1)
    eval_seeds = [10_000 + k for k in range(args.eval_seeds)]
    scen = [("paper", []), ("crowded", []), ("paper", SQUARE20)]
    ep = 0
    for it in range(args.iters):
        beta = args.beta_decay**it
        for e in range(args.episodes):
            name, sets = scen[e % len(scen)]
            cap = args.duration * (2.0 if sets else 1.0)  # the 20 m square: to its end phase
            x, y, cov = episode(name, sets, 1000 + ep, args.expert, net, beta, rng, table,
                                cap, keep_every=2)  # fmt: skip
            ep += 1
            xs.append(x)
            ys.append(y)
            print(f"  it {it} ep {e} {name}: {len(y)} samples, covered {cov:.3f}", flush=True)
        X = np.concatenate(xs)
        Y = np.concatenate(ys).astype(np.int32)
        losses = []
        for _ in range(args.steps):
            idx = rng.integers(0, len(Y), 256)
            params, state, val = update(params, state, jnp.asarray(X[idx], jnp.float32),
                                        jnp.asarray(Y[idx]))  # fmt: skip
            losses.append(float(val))
        net = as_net(params)
        acc = float(np.mean(np.argmax(net.logits(X[-20000:]), 1) == Y[-20000:]))
        path = args.out / f"iter{it}.npz"
        save_net(path, net.window, table, list(net.weights), list(net.biases), args.expert,
                 args.hold, GOAL)  # fmt: skip
        t99 = evaluate(path, eval_seeds, 120.0)
        med = float(np.median(t99))
        if med <= best[0]:
            best = (med, it)
        wall = time.perf_counter() - t_start
        rows.append(f"{it},{beta:.4f},{len(Y)},{np.mean(losses[-100:]):.4f},{acc:.4f},{med},"
                    f"{' '.join(f'{t:.2f}' for t in t99)},{wall:.1f}")  # fmt: skip
        print(rows[-1], flush=True)
    (args.out / "curve.csv").write_text("\n".join(rows) + "\n")
    final = args.out / f"dagger_{args.expert}.npz"
    shutil.copyfile(args.out / f"iter{best[1]}.npz", final)
    # the fixture: a few inputs of the last iteration's data and the logits JAX computes
    from anisocov.policies.learned_net import load_net

    shipped = load_net(final)
    x_fix = X[:: max(1, len(X) // 5)][:5].astype(np.float32)
    p_fix = [
        (jnp.asarray(w), jnp.asarray(b))
        for w, b in zip(shipped.weights, shipped.biases, strict=True)
    ]
    logits = np.asarray(forward(p_fix, jnp.asarray(x_fix)))
    np.savez_compressed(args.out / "fixture.npz", x=x_fix, logits=logits)
    _plot(rows, args.out / "curve.png", args.expert)
    wall = time.perf_counter() - t_start
    print(f"kept iteration {best[1]} (median T99 {best[0]:.2f} s); wall {wall:.0f} s")
    if args.ship:
        shutil.copyfile(final, ROOT / "src/anisocov/policies/models" / final.name)
        (ROOT / "tests/data").mkdir(exist_ok=True)
        shutil.copyfile(
            args.out / "fixture.npz", ROOT / f"tests/data/learned_{args.expert}_step.npz"
        )
    return 0


def _plot(rows: list[str], path: Path, expert: str) -> None:
    import matplotlib.pyplot as plt

    its, meds, accs = [], [], []
    for line in rows[1:]:
        f = line.split(",")
        its.append(int(f[0]))
        accs.append(float(f[4]))
        meds.append(float(f[5]))
    fig, ax = plt.subplots(1, 2, figsize=(8, 3.2))
    ax[0].plot(its, [m if np.isfinite(m) else np.nan for m in meds], "o-")
    ax[0].set_xlabel("DAgger iteration (0: behaviour cloning)")
    ax[0].set_ylabel("held-out median T(99 %) [s]")
    ax[1].plot(its, accs, "o-")
    ax[1].set_xlabel("DAgger iteration")
    ax[1].set_ylabel(f"agreement with '{expert}'")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    raise SystemExit(main())
