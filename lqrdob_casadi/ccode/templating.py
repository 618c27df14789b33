"""The Jinja2 environment of the C templates (``templates/*.in.c|h``), shipped inside the package."""

from __future__ import annotations

import functools

import jinja2

__all__ = ["MAX_BANK_TRIES", "render_template"]

# The most copies <PREFIX>_BANK_TRIES may ask of a retuning step: written out, not looped, so every path
# of <prefix>_step_bank has a static cycle bound (codegen/m4cycles.py). Two is the default; more only
# help against publishes faster than a copy.
MAX_BANK_TRIES = 4


@functools.lru_cache(maxsize=1)
def _environment() -> jinja2.Environment:
    # StrictUndefined: a name missing from the context is an error, never an empty string in the C.
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("lqrdob_casadi.ccode", "templates"),
        undefined=jinja2.StrictUndefined,
        autoescape=False,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.globals["MAX_BANK_TRIES"] = MAX_BANK_TRIES
    return env


def render_template(name: str, ctx: dict, fname: str) -> str:
    """Render ``templates/<name>`` from the context; ``fname`` is the output file's name (for its banner)."""
    return _environment().get_template(name).render(ctx, fname=fname)
