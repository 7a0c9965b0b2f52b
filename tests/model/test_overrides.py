"""Overrides (``--set``) are parsed once where they enter: the command line, scenario files, campaigns."""

from __future__ import annotations

import json
import math

import pytest

from orchestrator.errors import ScenarioError
from orchestrator.model.overrides import (
    OverrideError,
    format_override,
    parse_override,
    parse_overrides,
)
from orchestrator.model.scenario import Scenario


def test_a_text_is_parsed_into_a_name_and_a_float_that_formats_back_to_the_same_double():
    for value in (1.2, 0.1 + 0.2, -3.0, 1e-300, 2.0 ** 60, -0.0):
        name, parsed = parse_override(f"controller.k={value!r}")
        assert name == "controller.k" and parsed == value and math.copysign(1, parsed) == math.copysign(1, value)
        assert parse_override(format_override(name, parsed)) == (name, parsed)
    assert format_override("plant.n_substeps", 20.0) == "plant.n_substeps=20"
    assert parse_override(" k = abc ") == ("k", "abc")    # a text stays text (only a String variable takes it)


@pytest.mark.parametrize("text, words", [("k", "expected name=value"), ("=1", "the name is empty")])
def test_a_malformed_entry_is_one_line(text, words):
    with pytest.raises(ScenarioError, match=words):
        parse_override(text)


def test_the_same_name_twice_with_two_values_is_refused_and_names_the_entry():
    assert parse_overrides(["k=1", "k=1.0"]) == {"k": 1.0}
    with pytest.raises(OverrideError) as exc:
        parse_overrides(["controller.k=1", "controller.k=2"])
    assert exc.value.name == "controller.k" and "set twice (to 1 and 2)" in str(exc.value)


def test_a_scenario_file_takes_sets_or_an_overrides_mapping(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps({"sets": ["controller.k=1.5", "plant.n_substeps=20"]}))
    b.write_text(json.dumps({"overrides": {"controller.k": 1.5, "plant.n_substeps": 20}}))
    assert Scenario.from_file(a).overrides == Scenario.from_file(b).overrides == {
        "controller.k": 1.5, "plant.n_substeps": 20.0}
    bad = tmp_path / "c.json"
    bad.write_text(json.dumps({"overrides": {"controller.k": [1]}}))
    with pytest.raises(ScenarioError, match="must be a number or a text"):
        Scenario.from_file(bad)
