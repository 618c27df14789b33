"""The one compile-and-cache module: C sources to a shared library, built once and kept.

Both the simulator (a CasADi Function generated to C, :func:`compile_function`) and the software
in the loop (the shipped controller and its shim, :mod:`.sil`) build through
:func:`build_library`: one compiler look-up (``$CC``, default ``gcc``), one cache folder
(``$LQRDOB_CACHE_DIR``, default ``$XDG_CACHE_HOME/lqrdob-casadi`` or ``~/.cache/lqrdob-casadi``).

A cache entry is a folder named by a hash of the sources and the compiler command. It is built in
a staging folder beside it and renamed into place only when complete, so a concurrent run never
loads half a library and a killed build leaves no entry; its staging folder is swept by the next
build once the process that made it is gone.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from .errors import CodegenError

__all__ = ["Compiled", "c_compiler", "default_cache_dir", "build_library", "compile_function", "CFLAGS", "CACHE_ENV"]

CACHE_ENV = "LQRDOB_CACHE_DIR"
# -O2 -fPIC for a loadable library; CasADi's generated code and the shipped controller are C99.
CFLAGS = ("-O2", "-std=c99", "-fPIC")
_STAGE = ".partial-"


@dataclass(frozen=True)
class Compiled:
    """A compiled Function and what it cost: ``compile_s`` is 0 for a cache hit (source generation aside)."""

    function: ca.Function
    path: Path
    compile_s: float
    cached: bool


def c_compiler(cc: str | None = None) -> str | None:
    """The C compiler to use: ``cc``, else ``$CC``, else ``gcc``; its full path, or None when absent."""
    return shutil.which(cc or os.environ.get("CC") or "gcc")


def default_cache_dir() -> Path:
    """``$LQRDOB_CACHE_DIR``, else ``$XDG_CACHE_HOME/lqrdob-casadi``, else ``~/.cache/lqrdob-casadi``."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "lqrdob-casadi"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def _sweep(root: Path) -> None:
    """Remove staging folders whose build process is gone (killed mid-build)."""
    for stage in root.glob(_STAGE + "*"):
        try:
            pid = int(stage.name[len(_STAGE) :].split("-")[0])
        except ValueError:
            continue
        if pid != os.getpid() and not _pid_alive(pid):
            shutil.rmtree(stage, ignore_errors=True)


def build_library(
    files: dict[str, str],
    *,
    name: str,
    cflags: tuple[str, ...] = CFLAGS,
    ldflags: tuple[str, ...] = (),
    cc: str | None = None,
    cache_dir: str | Path | None = None,
) -> tuple[Path, bool]:
    """Compile the ``.c`` files of ``files`` (file name -> text) into ``lib<name>.so``, cached.

    Returns the library's path and whether the cache had it.

    Raises
    ------
    CodegenError
        Without a C compiler, or when it fails (its command and output are in the message).
    """
    compiler = c_compiler(cc)
    if compiler is None:
        raise CodegenError(
            f"no C compiler {cc or os.environ.get('CC') or 'gcc'!r} on PATH; install gcc or set $CC "
            "(the simulator also runs without one: compiled=False, or lqrdob simulate --no-compile)"
        )
    link = ("-shared", *(("-Wl,-Bsymbolic",) if sys.platform.startswith("linux") else ()), *ldflags)
    cmd_key = " ".join([os.path.basename(compiler), *cflags, *link, sys.platform])
    key = hashlib.sha256(cmd_key.encode() + b"\0")
    for n in sorted(files):
        key.update(n.encode() + b"\0" + files[n].encode() + b"\0")
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    final = root / f"{name}-{key.hexdigest()[:20]}"
    lib = final / f"lib{name}.so"
    if lib.exists():
        return lib, True
    try:
        root.mkdir(parents=True, exist_ok=True)
        _sweep(root)
        stage = Path(tempfile.mkdtemp(prefix=f"{_STAGE}{os.getpid()}-", dir=root))
    except OSError as exc:
        raise CodegenError(f"cannot write the build cache {str(root)!r} ({exc.strerror}); set ${CACHE_ENV}") from None
    try:
        for n, text in files.items():
            (stage / n).write_text(text, encoding="utf-8")
        sources = [str(stage / n) for n in sorted(files) if n.endswith(".c")]
        cmd = [compiler, *cflags, *link, "-o", str(stage / lib.name), *sources, "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise CodegenError(
                f"{os.path.basename(compiler)} failed building lib{name}.so (exit {proc.returncode}): {' '.join(cmd)}\n"
                f"{(proc.stdout + proc.stderr)[-2000:]}"
            )
        try:
            os.replace(stage, final)
        except OSError:  # another process finished the same build first: theirs is as good
            pass
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return lib, False


def compile_function(f: ca.Function, *, cache_dir: str | Path | None = None) -> Compiled:
    """Generate C for ``f``, compile it (or find it in the cache) and load it.

    Raises
    ------
    CodegenError
        When there is no C compiler, or the compiler or the loader fails (with the compiler's output).
    """
    t0 = time.perf_counter()
    name = f.name()
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    gen.add(f)
    lib, cached = build_library({f"{name}.c": gen.dump()}, name=name, cache_dir=cache_dir)
    compile_s = 0.0 if cached else time.perf_counter() - t0
    try:
        loaded = ca.external(name, str(lib))
    except RuntimeError as exc:
        raise CodegenError(f"cannot load the compiled {lib}: {exc}") from None
    return Compiled(loaded, lib, compile_s, cached)
