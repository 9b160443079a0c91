"""Every scenario key is documented: in docs/guide.md and in the commented paper.toml."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import pytest
from pydantic import BaseModel

from anisocov.config.loading import builtin_names, load_scenario
from anisocov.config.scenario import Scenario

ROOT = Path(__file__).resolve().parents[1]


def _keys(model: type[BaseModel], prefix: str = "") -> list[str]:
    out = []
    for name, field in model.model_fields.items():
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            out += _keys(ann, f"{prefix}{name}.")
        else:
            out.append(prefix + name)
    return out


KEYS = _keys(Scenario)


@pytest.mark.parametrize("key", KEYS)
def test_key_in_guide(key):
    assert f"`{key.rsplit('.', 1)[-1]}`" in (ROOT / "docs" / "guide.md").read_text()


@pytest.mark.parametrize("key", KEYS)
def test_key_in_paper_toml(key):
    text = (resources.files("anisocov") / "scenarios" / "paper.toml").read_text()
    leaf = key.rsplit(".", 1)[-1]
    lines = [ln.lstrip("# ").split("=")[0].strip() for ln in text.splitlines()]
    assert leaf in lines


@pytest.mark.parametrize("name", builtin_names())
def test_builtin_scenarios_load(name):
    assert load_scenario(name).name == name


# ------------------------------------------------------- defaults quoted in the documentation

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]


def _resolved(scn: Scenario, key: str):
    """The value a run uses for `key`: the field, or the scenario's derived default for keys
    whose field default is None (beta, exclusion, standoff, k_av)."""
    from anisocov.world.gains import k_av

    section, leaf = key.split(".")
    value = getattr(getattr(scn, section), leaf)
    if value is None and leaf == "k_av":
        value = k_av(scn)
    elif value is None:
        value = getattr(scn, leaf, None)  # None: an optional key whose absence means "off"
    return value


def test_paper_toml_values_are_the_schema_defaults():
    """paper.toml documents every default, also the derived ones it shows commented out
    (`# exclusion = 4.5`): each of its `key = value` lines equals what a run uses when the key
    is not set at all."""
    text = (resources.files("anisocov") / "scenarios" / "paper.toml").read_text()
    scn = Scenario()
    section, checked = "", 0
    for line in text.splitlines():
        body = line.lstrip("# ").split(" #")[0].strip()
        if body.startswith("[") and body.endswith("]"):
            section = body.strip("[]")
            continue
        if not section or "=" not in body or body.startswith("e.g"):
            continue
        leaf = body.split("=")[0].strip()
        if f"{section}.{leaf}" not in KEYS:
            continue
        quoted = tomllib.loads(body)[leaf]
        value = _resolved(scn, f"{section}.{leaf}")
        if value is None:  # an example value of an option that is off unless set
            assert line.lstrip().startswith("#"), (section, leaf, "an unset option is quoted set")
            continue
        if isinstance(value, float):
            assert quoted == pytest.approx(value, rel=5e-3), (section, leaf, quoted, value)
        else:
            assert quoted == value or list(quoted) == list(value), (section, leaf, quoted, value)
        checked += 1
    assert checked >= 50


# (key, how docs/guide.md quotes its default): the value comes from the schema, so changing a
# default without the guide fails here. Derived defaults use the scenario's resolution.
GUIDE_DEFAULTS = [
    ("simulation.dt", "dt = {:g} s"),
    ("domain.cell", "{:g} m cells"),
    ("agents.start_margin", "≥ {:g} m from the walls"),
    ("agents.start_separation", "≥ R = {:g} m apart"),
    ("avoidance.omega_max", "±ω_max = {:g} rad/s"),
    ("supervisor.check_period", "check every {:g} s"),
    ("supervisor.stall_rate", "< {:g} s⁻¹"),
    ("supervisor.exclusion", "(r + R)/2 = {:g} m"),
    ("supervisor.transit_speed", "at {:g} m/s"),
    ("supervisor.headings", "of {} headings"),
    ("avoidance.max_substep", "sub-steps of at most {:g} m"),
    ("avoidance.k_av", "= {:.2f}"),
    ("supervisor.mu1", "| {:g} m⁻¹, "),
    ("limits.max_steps", "`max_steps` (default {:,}"),
    ("limits.max_records", "`max_records` (default {:,}"),
    ("limits.max_snapshot_cells", "`max_snapshot_cells` (default {:,}"),
]


@pytest.mark.parametrize(("key", "template"), GUIDE_DEFAULTS, ids=[k for k, _ in GUIDE_DEFAULTS])
def test_guide_quotes_the_current_defaults(key, template):
    guide = (ROOT / "docs" / "guide.md").read_text(encoding="utf-8")
    assert template.format(_resolved(Scenario(), key)) in guide


def test_guide_quotes_the_waypoint_fallback():
    """The exclusion fallback is r + max_substep (simulation.setup), 3.25 m by default."""
    scn = Scenario()
    fallback = scn.avoidance.safety_radius + scn.avoidance.max_substep
    guide = (ROOT / "docs" / "guide.md").read_text(encoding="utf-8")
    assert f"r + max_substep = {fallback:g} m" in guide


def test_results_doc_reproduces_at_head():
    """docs/results.md is generated (benchmarks/results_doc.py); its first per-seed row of the
    default variant (seed 0, covered fraction at 50 s, three decimals) must come out of the
    current code. A change that moves trajectories fails here until the page is regenerated.
    The row is exact for one build on one kind of CPU (numpy, numba and libm versions; an ulp
    moves this number by ~0.03, docs/results.md): on another, regenerate the page."""
    from anisocov.sim.simulation import Simulation

    lines = (ROOT / "docs" / "results.md").read_text(encoding="utf-8").splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("### ascent law (default)"))
    row = next(ln for ln in lines[head:] if ln.startswith("| 0 |"))
    documented = row.split("|")[2].strip()
    scn = load_scenario("paper", ["simulation.duration=50", "simulation.checkpoints=[50]"])
    got = Simulation(scn, 0).run().summary["coverage_at"]["50"]
    assert f"{got:.3f}" == documented, "docs/results.md drifted: python benchmarks/results_doc.py"


def test_every_test_the_faults_table_names_exists():
    """docs/safety.md's "Faults and limits" table names a test for each case: each exists."""
    import re

    text = (ROOT / "docs" / "safety.md").read_text()
    table = text[text.index("## Faults and limits") :]
    missing, seen = [], 0
    for cell in re.findall(r"\|\s*([^|]*test_\w+\.py::[^|]*)\|\s*$", table, re.M):
        names = re.findall(r"`?(?:(test_\w+\.py)::)?(test_\w+)(?:\[[^\]]*\])?`?", cell)
        current = None
        for file, name in names:
            current = file or current
            source = (ROOT / "tests" / current).read_text() if current else ""
            seen += 1
            if f"def {name}(" not in source:
                missing.append(f"{current}::{name}")
    assert seen > 100 and missing == []


def test_the_architecture_page_names_every_layer_in_order():
    """docs/architecture.md's table lists the layers of tests/test_architecture.py's table, in
    its order, and every subpackage of src/anisocov is one of them."""
    import re

    from test_architecture import LAYERS

    text = (ROOT / "docs" / "architecture.md").read_text()
    rows = re.findall(r"^\| `([a-z_]+)/?` \|", text, re.M)
    assert rows == [name.removeprefix("anisocov.") for name in LAYERS]
    packages = {p.parent.name for p in (ROOT / "src" / "anisocov").glob("*/__init__.py")}
    assert packages == {name.removeprefix("anisocov.") for name in LAYERS[1:-1]}
