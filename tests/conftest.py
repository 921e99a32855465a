"""Fixtures shared by the test files.

The hand-built CasADi models (pendulum, oscillator, slider crank) live in
``tests/_models.py`` and are imported from there; this file holds what is
worth building once per run.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from symflex.build import Built, build
from symflex.model import load_model

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="session")
def example():
    """``example(name)``: ``build(load_model(examples/<name>.toml))`` (model, equations, CasADi model), built once
    per run and shared by every test that asks for it, so read-only: derive your own to change it."""
    cache: dict[str, Built] = {}

    def get(name: str) -> Built:
        if name not in cache:
            cache[name] = build(load_model(EXAMPLES / f"{name}.toml"))
        return cache[name]

    return get
