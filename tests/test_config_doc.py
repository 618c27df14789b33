"""docs/config.md lists exactly the keys the parser accepts (issue 9: one page for every config key)."""

import re
import tomllib
from pathlib import Path

import pytest

from lqrdob_casadi.errors import ConfigError
from lqrdob_casadi.model.config import SCHEMA, parse, preset_text
from lqrdob_casadi.model.scenario import parse as scenario

DOC = Path(__file__).resolve().parents[1] / "docs" / "config.md"


def _doc_rows():
    rows = set()
    for line in DOC.read_text().splitlines():
        m = re.match(r"\|\s*(\[\w+\]|\(top level\))\s*\|\s*`(\w+)`\s*\|([^|]*)\|([^|]*)\|([^|]*)\|", line)
        if m:
            section = "" if m.group(1) == "(top level)" else m.group(1)[1:-1]
            rows.add((section, m.group(2), m.group(3).strip(), m.group(4).strip(), m.group(5).strip()))
    return rows


def test_the_page_lists_every_key_of_the_schema_with_type_unit_and_default():
    assert _doc_rows() == {(k.section, k.key, k.type, k.unit, k.default) for k in SCHEMA}


def test_the_scenario_keys_of_the_schema_are_the_parsers():
    assert {k.key for k in SCHEMA if k.section == "scenario"} == set(scenario.KEYS)


@pytest.mark.parametrize("section", ["axis", "reference", "loop", "lqr", "observer"])
def test_a_key_outside_the_schema_is_refused_and_every_schema_key_is_known(section):
    data = tomllib.loads(preset_text("paper"))
    data.setdefault(section, {})["not_a_key"] = 1.0
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['not_a_key'\]"):
        parse(data)


def test_the_robustness_keys_of_the_schema_are_the_parsers():
    from lqrdob_casadi.model.scenario.spread import KEYS

    assert {k.key for k in SCHEMA if k.section == "robustness"} == set(KEYS)
