"""Random TOML documents through config.parse and design: a result or a documented error, nothing else.

The documents are the paper preset with random edits: any schema key (or an unknown one) set to a
random value of a random type and magnitude (1e-300 to 1e300, NaN, +-Inf, strings, lists, empty
tables), sections dropped or emptied, and mild rescalings of the numbers so that many documents
are still valid and the design itself runs, not only the parser.
"""

from __future__ import annotations

import math
import tomllib
from collections import Counter

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lqrdob_casadi.errors import LqrdobError
from lqrdob_casadi.model.config import SCHEMA, parse, preset_text
from lqrdob_casadi.synthesis.pipeline import design

BASE = tomllib.loads(preset_text("paper"))
KEYS = [(k.section, k.key) for k in SCHEMA if k.section != "scenario"] + [("axis", "bogus"), ("", "bogus")]
MAGNITUDES = st.sampled_from(
    [0.0, 1e-300, 1e-12, 1e-3, 1.0, 7.0, 1e3, 1e12, 1e300, -1e300, -1.0, math.nan, math.inf, -math.inf]
)
SCALARS = st.one_of(
    MAGNITUDES,
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**400), 10**400),
    st.booleans(),
    st.text(max_size=8),
)
VALUES = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=3),
    st.lists(st.lists(MAGNITUDES, max_size=3), max_size=3),
    st.just({}),
    st.dictionaries(st.text(max_size=4), SCALARS, max_size=2),
)


def _scale(value, factor):
    if isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float)):
        return value * factor
    if isinstance(value, list):
        return [_scale(v, factor) for v in value]
    return value


@st.composite
def documents(draw):
    doc = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    kind = draw(st.sampled_from(["rescale", "rescale", "rescale", "edit", "edit", "section"]))
    if kind == "rescale":  # valid most of the time: the design runs
        for section, key in draw(
            st.lists(
                st.sampled_from(
                    [("axis", "K"), ("axis", "a"), ("axis", "b"), ("lqr", "R"), ("loop", "Ts"), ("lqr", "Q")]
                ),
                min_size=1,
                max_size=2,
            )
        ):
            doc[section][key] = _scale(doc[section][key], draw(st.floats(0.5, 2.0)))
    elif kind == "edit":
        for section, key in draw(st.lists(st.sampled_from(KEYS), min_size=1, max_size=3)):
            target = doc if not section else doc.setdefault(section, {})
            if isinstance(target, dict):
                target[key] = draw(VALUES)
    else:
        section = draw(st.sampled_from(["axis", "reference", "loop", "lqr", "observer", "scenario"]))
        doc[section] = draw(st.sampled_from([{}, None, 1.0, "x", []]))
        if doc[section] is None:
            del doc[section]
    return doc


def test_random_documents_give_a_design_or_a_documented_error():
    outcomes = Counter()

    @settings(max_examples=60, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(doc=documents())
    def check(doc):
        try:
            design(parse(doc))
        except LqrdobError as exc:
            assert str(exc), "an error must say what went wrong"
            outcomes[type(exc).__name__] += 1
        else:
            outcomes["design"] += 1

    check()
    # The strategy keeps a third of the documents valid; fewer designs means it stopped testing design().
    assert outcomes["design"] >= 15, outcomes
