"""Compile a CasADi Function to a shared library once and load it back with ``casadi.external``.

The library is cached under a hash of the generated source and the compiler command, so a second
run of the same simulation (same design, same length) loads it without compiling. Writes are
atomic (compile to a temporary name, then rename), so concurrent runs never load half a file.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from ..errors import CodegenError

__all__ = ["Compiled", "c_compiler", "default_cache_dir", "compile_function"]

# -O2 as the issue asks; -fPIC -shared for a loadable library. CasADi's generated code is C99.
CFLAGS = ("-O2", "-std=c99", "-fPIC", "-shared")


@dataclass(frozen=True)
class Compiled:
    """A compiled Function and what it cost: ``compile_s`` is 0 for a cache hit (source generation aside)."""

    function: ca.Function
    path: Path
    compile_s: float
    cached: bool


def c_compiler() -> str | None:
    """The C compiler to use (``$CC``, default ``gcc``), or None when there is none."""
    return shutil.which(os.environ.get("CC", "gcc"))


def default_cache_dir() -> Path:
    """``$LQRDOB_CACHE_DIR``, else ``$XDG_CACHE_HOME/lqrdob-casadi``, else ``~/.cache/lqrdob-casadi``."""
    if os.environ.get("LQRDOB_CACHE_DIR"):
        return Path(os.environ["LQRDOB_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "lqrdob-casadi"


def compile_function(f: ca.Function, *, cache_dir: str | Path | None = None) -> Compiled:
    """Generate C for ``f``, compile it (or find it in the cache) and load it.

    Raises
    ------
    CodegenError
        When there is no C compiler, or the compiler or the loader fails (with the compiler's output).
    """
    cc = c_compiler()
    if cc is None:
        raise CodegenError("no C compiler found (set $CC or install gcc); use compiled=False for the CasADi VM")
    t0 = time.perf_counter()
    name = f.name()
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(f)
    source = gen.dump()
    cmd = (cc, *CFLAGS)
    digest = hashlib.sha256("\0".join([*cmd, source]).encode()).hexdigest()[:20]
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    lib = folder / f"{name}-{digest}.so"
    cached = lib.exists()
    if not cached:
        with tempfile.TemporaryDirectory(dir=folder) as tmp:
            c_file, tmp_lib = Path(tmp) / f"{name}.c", Path(tmp) / f"{name}.so"
            c_file.write_text(source)
            proc = subprocess.run([*cmd, str(c_file), "-o", str(tmp_lib), "-lm"], capture_output=True, text=True)
            if proc.returncode != 0:
                raise CodegenError(f"{cc} failed on the generated {name}.c (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
            os.replace(tmp_lib, lib)
    compile_s = 0.0 if cached else time.perf_counter() - t0
    try:
        loaded = ca.external(name, str(lib))
    except RuntimeError as exc:
        raise CodegenError(f"cannot load the compiled {lib}: {exc}") from None
    return Compiled(loaded, lib, compile_s, cached)
