"""The policy host: the registry, the example of docs/policies.md, the common limits and faults
the loop applies to every policy, and the `printed` policy against the law switch it replaces."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest

from anisocov import load_scenario
from anisocov.config.sections import ScenarioError
from anisocov.policies import PolicyError, check_options, policy_class, policy_names
from anisocov.sim.simulation import Simulation

ROOT = Path(__file__).resolve().parents[1]
ONE_AGENT = ["agents.count=1", "agents.poses=[[2.0, 7.5, 0.0]]", "supervisor.enabled=false"]


@pytest.fixture
def mypolicies(tmp_path, monkeypatch):
    """The policy of docs/policies.md, saved as mypolicies.py on the path."""
    text = (ROOT / "docs" / "policies.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S)
    assert code is not None
    (tmp_path / "mypolicies.py").write_text(code.group(1))
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "mypolicies:Straight"
    sys.modules.pop("mypolicies", None)


def test_the_documented_policy_drives_straight(mypolicies):
    """u = 0.5, omega = 0 from (2, 7.5, 0) for 10 s: x = 2 + 0.5 t exactly (arc of zero turn)."""
    scn = load_scenario("paper", [*ONE_AGENT, f'policy.name="{mypolicies}"',
                                  "simulation.duration=10"])  # fmt: skip
    ds = Simulation(scn, trust_code=True).run().dataset
    t = ds["time"].values
    np.testing.assert_allclose(ds["pos_x"].values[:, 0], 2.0 + 0.5 * t, atol=1e-9)
    np.testing.assert_allclose(ds["pos_y"].values[:, 0], 7.5, atol=1e-12)
    assert ds.attrs["policy"] == mypolicies


def test_a_documented_policy_takes_its_options_table(mypolicies, tmp_path):
    text = load_scenario("paper", [*ONE_AGENT, "simulation.duration=4"]).to_toml()
    mine = f'[policy]\nname = "{mypolicies}"\n\n[policy."{mypolicies}"]\nspeed = 1.0'
    text = text.replace('[policy]\nname = "paper"', mine)
    path = tmp_path / "straight.toml"
    path.write_text(text)
    ds = Simulation(load_scenario(path), trust_code=True).run().dataset
    assert ds["pos_x"].values[-1, 0] == pytest.approx(2.0 + 1.0 * 4.0, abs=1e-9)
    bad = text.replace("\nspeed = 1.0", "\nsped = 1.0")  # not supervisor.transit_speed
    path.write_text(bad)
    scn = load_scenario(path)  # the options of a user policy live in its code, not imported here
    with pytest.raises(PolicyError, match="unknown option 'sped'; did you mean 'speed'"):
        Simulation(scn, trust_code=True)  # checked once the code may be imported


def test_the_speed_limit_binds_every_policy(mypolicies):
    """max_speed = 0.2 caps the documented policy's 0.5 m/s: x = 2 + 0.2 t."""
    scn = load_scenario("paper", [*ONE_AGENT, f'policy.name="{mypolicies}"',
                                  "policy.max_speed=0.2", "simulation.duration=10"])  # fmt: skip
    res = Simulation(scn, trust_code=True).run()
    ds = res.dataset
    np.testing.assert_allclose(ds["pos_x"].values[:, 0], 2.0 + 0.2 * ds["time"].values, atol=1e-9)
    assert res.summary["speed_max"] == pytest.approx(0.2, rel=1e-9)
    assert res.summary["path_length_per_agent"] == pytest.approx(2.0, rel=1e-9)


def test_the_paper_law_obeys_the_common_limits():
    res = Simulation(load_scenario("crowded", ["policy.max_speed=0.4", "policy.max_turn_rate=0.5",
                                               "simulation.duration=30"])).run()  # fmt: skip
    ds = res.dataset
    assert float(np.abs(ds["u"]).max()) <= 0.4 and float(np.abs(ds["omega"]).max()) <= 0.5
    assert res.summary["speed_max"] <= 0.4 * (1 + 1e-9)  # what they drove (chord / dt, rounding)


def test_a_frozen_agent_stays_put_under_any_policy(mypolicies):
    scn = load_scenario("paper", [*ONE_AGENT, f'policy.name="{mypolicies}"',
                                  "faults.freeze=[{agent = 0, time = 2.0}]",
                                  "simulation.duration=6"])  # fmt: skip
    ds = Simulation(scn, trust_code=True).run().dataset
    x = ds["pos_x"].values[:, 0]
    assert x[-1] == pytest.approx(2.0 + 0.5 * 2.0, abs=1e-9)


def test_the_printed_policy_is_the_printed_law():
    """policy.name = printed gives the very run of coverage.law = printed (the switch it names)."""
    a = Simulation(load_scenario("paper", ["policy.name=printed",
                                           "simulation.duration=60"])).run().dataset  # fmt: skip
    b = Simulation(load_scenario("paper", ["coverage.law=printed",
                                           "simulation.duration=60"])).run().dataset  # fmt: skip
    for name in ("pos_x", "pos_y", "theta", "u", "omega", "final_coverage"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    c = Simulation(load_scenario("paper", ["simulation.duration=60"])).run().dataset
    assert not np.array_equal(a["pos_x"].values, c["pos_x"].values)


def test_unknown_policies_are_refused_with_a_suggestion():
    with pytest.raises(ScenarioError, match="unknown policy 'lawnmowr'; did you mean 'lawnmower'"):
        load_scenario("paper", ["policy.name=lawnmowr"])
    with pytest.raises(ScenarioError, match=r"unknown key 'policy\.cvtt'; did you mean 'cvt'"):
        load_scenario("paper", ["policy.cvtt.period=1"])
    with pytest.raises(PolicyError, match="cannot be imported"):
        policy_class("no_such_module:Thing", trust_code=True)
    with pytest.raises(PolicyError, match="not a subclass"):
        policy_class("numpy:ndarray", trust_code=True)


def test_every_builtin_policy_imports_and_validates_its_defaults():
    for name in policy_names():
        cls = policy_class(name)
        assert cls.name == name
        assert isinstance(check_options(name, {}), dict)


def test_a_disc_sensor_runs_on_the_compiled_engine():
    """The disc compiles since issue 26 (`kernels.sensing_disc`): the isotropic policy with
    simulation.kernel = numba validates and deposits through the numba engine."""
    from anisocov.kernels import available

    scn = load_scenario("paper", ["policy.name=isotropic", "simulation.kernel=numba"])
    if available():
        from anisocov.sim.simulation import Simulation

        assert Simulation(scn).engine.name == "numba"
    assert load_scenario("paper", ["policy.name=isotropic", "simulation.kernel=auto"])


def test_an_infinite_control_is_caught_even_under_the_limits(tmp_path, monkeypatch):
    """A policy returning u = inf fails loudly with the limits on too (they would clip it)."""
    (tmp_path / "badpol.py").write_text(
        "import numpy as np\n"
        "from anisocov.policies.base import Policy\n"
        "class Inf(Policy):\n"
        "    name = 'inf'\n"
        "    def nominal(self, obs):\n"
        "        return np.column_stack([np.full(len(obs.poses), np.inf),"
        " np.zeros(len(obs.poses))])\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    from anisocov.sim.simulation import SimulationError

    for limits in ([], ["policy.max_speed=1.0"]):
        scn = load_scenario("paper", [*ONE_AGENT, 'policy.name="badpol:Inf"',
                                      "simulation.duration=1", *limits])  # fmt: skip
        with pytest.raises(SimulationError, match=r"agent 0 .* u became inf in the policy badpol"):
            Simulation(scn, trust_code=True).run()
    sys.modules.pop("badpol", None)


def test_the_guard_counts_a_wall_it_holds_an_agent_at(mypolicies):
    """Driving straight at 0.5 m/s from x = 2 the agent meets the wall x = 15 at t = 26 s; the
    guard then holds it there for the remaining 4 s (80 steps): counted as guard-limited steps,
    not as pair brakes, and the path length is the 13 m it could drive."""
    scn = load_scenario("paper", [*ONE_AGENT, f'policy.name="{mypolicies}"',
                                  "simulation.duration=30"])  # fmt: skip
    res = Simulation(scn, trust_code=True).run()
    s = res.summary
    assert s["steps_guard_braked"] == 0 and s["steps_outside_domain"] == 0
    assert 78 <= s["steps_guard_limited"] <= 81
    assert s["path_length_per_agent"] == pytest.approx(13.0, abs=0.03)
    assert res.dataset["pos_x"].values[-1, 0] == pytest.approx(15.0, abs=0.03)
