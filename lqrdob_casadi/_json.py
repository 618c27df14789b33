"""One walker from the result dataclasses to JSON-able values: every ``--json`` output goes through it.

``to_jsonable`` turns a dataclass into a dict of its fields (in declaration order), a mapping into a
dict, a tuple or list into a list, a numpy array into (nested) lists, an enum into its value and a
float that is not finite (``nan``, ``inf``) into ``None``, so ``json.dumps`` writes standard JSON
(never ``NaN`` or ``Infinity``). A field can say how it is written with :data:`JSON` in its
metadata: ``False`` leaves it out, ``"omit-none"`` leaves it out when it is None, a callable maps its
value first (e.g. :func:`flat`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from enum import Enum
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = ["JSON", "FLAT", "OMIT_NONE", "SKIP", "flat", "to_jsonable"]

JSON = "json"
"""The field-metadata key the walker reads."""


def flat(value: Any) -> Any:
    """A (1, n) gain row as the flat list ``[g1, ..., gn]`` the reports print; None stays None."""
    return None if value is None else np.ravel(value)


FLAT: Mapping[str, Callable[[Any], Any]] = MappingProxyType({JSON: flat})
"""Metadata for a field written flat: ``K: np.ndarray = field(metadata=FLAT)``."""
SKIP: Mapping[str, bool] = MappingProxyType({JSON: False})
"""Metadata for a field left out of the JSON (e.g. whole simulated runs)."""
OMIT_NONE: Mapping[str, str] = MappingProxyType({JSON: "omit-none"})
"""Metadata for a field left out of the JSON when it is None (a figure that only some rows have)."""


def to_jsonable(obj: Any, *, exclude: tuple[str, ...] = ()) -> Any:
    """``obj`` as values that ``json.dumps`` writes as standard JSON.

    Parameters
    ----------
    obj : dataclass instance, mapping, sequence, array, enum, number, str or None
    exclude : tuple of str
        Field names of a top-level dataclass to leave out.

    Raises
    ------
    TypeError
        For a value of any other type (an object with no JSON form is a bug, not something to
        write as its ``repr``).
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {}
        for f in dataclasses.fields(obj):
            how = f.metadata.get(JSON, True)
            if f.name in exclude or how is False:
                continue
            value = getattr(obj, f.name)
            if how == "omit-none" and value is None:
                continue
            out[f.name] = to_jsonable(how(value) if callable(how) else value)
        return out
    if isinstance(obj, Enum):  # before str: a StrEnum is a str
        return to_jsonable(obj.value)
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, int):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, Mapping):
        return {_key(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    raise TypeError(f"to_jsonable: no JSON form for a {type(obj).__name__}: {obj!r}")


def _key(k: Any) -> str:
    if isinstance(k, Enum):
        k = k.value
    if not isinstance(k, str):
        raise TypeError(f"to_jsonable: mapping keys must be str (JSON object keys); got {type(k).__name__} {k!r}")
    return k
