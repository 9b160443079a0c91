"""Every scenario key is documented: in docs/guide.md and in the commented paper.toml."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import pytest
from pydantic import BaseModel

from anisocov.scenario import Scenario, builtin_names, load_scenario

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
