"""Fixtures shared by the test files.

The hand-built CasADi models (pendulum, oscillator, slider crank) live in
``tests/_models.py`` and are imported from there; this file holds what is
worth building once per run.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from symflex.commands.derive import Prepared, prepare

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="session")
def example():
    """``example(name)``: ``prepare(examples/<name>.toml)`` (model, equations, CasADi model), derived once
    per run and shared by every test that asks for it, so read-only: derive your own to change it."""
    cache: dict[str, Prepared] = {}

    def get(name: str) -> Prepared:
        if name not in cache:
            cache[name] = prepare(str(EXAMPLES / f"{name}.toml"))
        return cache[name]

    return get
