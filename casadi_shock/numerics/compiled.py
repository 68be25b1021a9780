"""The Functions a solve evaluates most, as generated C compiled once and kept on disk.

Optional: nothing is compiled until ``casadi-shock compile`` (:func:`compile_wanted`) runs, and
where the cache holds no compiled Function, or no C compiler was found, CasADi's virtual machine
evaluates the Function as before. The compiled code is CasADi's own C for the same expression
graph, built without ``-ffast-math``: it gives the virtual machine's numbers (bit for bit on
every Function measured).

Each compiled Function is one shared library in :func:`cache_folder`, named by

- a digest of what the C depends on: this package's source files, CasADi's version, the
  compiler and its flags (a changed package or CasADi does not find the old files);
- the Function's name and the arguments of the builder that made it (its discretisation,
  polynomial length, ...);
- the SHA-256 of the library itself.

A library whose bytes do not give the SHA-256 in its name (corrupt, or cut short), or whose
Function does not agree with the one built here at a probe input (stale), is deleted and never
loaded; it is built again by the next ``casadi-shock compile``. A library is written to a
temporary file and moved into place in one step, so processes that compile at once each leave a
whole library (the same one: the compiler's output does not vary).
"""

from __future__ import annotations

import collections
import concurrent.futures
import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

#: The cache folder, where set (default: the user's cache folder for casadi-shock, from
#: platformdirs); "off": no cache, every Function evaluated by CasADi's virtual machine.
FOLDER_VARIABLE = "CASADI_SHOCK_CACHE"
#: The C compiler: $CC, else the first of these on the PATH.
COMPILERS = ("cc", "gcc", "clang")
#: -O1: within a few percent of -O2's speed here, in half the compile time (explicit_check:
#: 3.2 s to compile, 52 us against 220 us in the virtual machine). No fused multiply-adds, which
#: the virtual machine does not make either.
FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")
#: Relative agreement a loaded library must show with the Function built here at the probe.
AGREEMENT = 1e-12
#: Functions remembered for the next compile_wanted(): the most recent ones.
REMEMBERED = 64

_LOCK = threading.Lock()
#: (folder, key) -> what was loaded from the key's library (None: nothing, or it was refused).
_loaded: dict[tuple[str, str], object] = {}
#: key -> the C source of its library, for compile_wanted().
_wanted: collections.OrderedDict[str, Callable[[], str]] = collections.OrderedDict()


def compiled(function: ca.Function, *identity) -> ca.Function:
    """``function`` compiled, where the cache holds it, else ``function`` itself.

    ``identity``: the arguments of the builder that made ``function``; with its name they say
    which Function it is. It is remembered for :func:`compile_wanted`.
    """
    name = function.name()
    symbol = _symbol(function_key(name, identity))

    def load(path: Path) -> ca.Function:
        external = ca.external(symbol, str(path))
        if not agrees(external, function):
            raise ValueError("stale")
        return external

    found = _library(name, identity, lambda: _source({symbol: function}), load)
    return function if found is None else found


def compiled_library(name: str, identity: tuple, functions: dict[str, ca.Function]) -> Path | None:
    """The path of a library that holds ``functions`` under their own names (an nlpsol's, which
    CasADi loads from a library by those names), where the cache holds it; else None."""

    def load(path: Path) -> Path:
        if not all(agrees(ca.external(symbol, str(path)), f) for symbol, f in functions.items()):
            raise ValueError("stale")
        return path

    return _library(name, identity, lambda: _source(functions), load)


def _library(name: str, identity: tuple, source: Callable[[], str], load: Callable[[Path], object]):
    """What ``load`` makes of the library of ``name`` and ``identity`` (None where the cache has
    none, is off, or the library is corrupt or stale: then it is deleted); remembers ``source``
    for compile_wanted()."""
    folder = cache_folder()
    if folder is None:
        return None
    key = function_key(name, identity)
    with _LOCK:
        _wanted[key] = source
        _wanted.move_to_end(key)
        while len(_wanted) > REMEMBERED:
            _wanted.popitem(last=False)
        if (str(folder), key) not in _loaded:
            _loaded[str(folder), key] = _load(folder, key, load)
        return _loaded[str(folder), key]


def cache_folder() -> Path | None:
    """Where compiled Functions are kept: see :data:`FOLDER_VARIABLE`; None for no cache."""
    given = os.environ.get(FOLDER_VARIABLE, "")
    if given.lower() == "off":
        return None
    if given:
        return Path(given)
    import platformdirs

    return Path(platformdirs.user_cache_dir("casadi-shock")) / "compiled"


def compiler() -> str | None:
    """The C compiler's path, or None."""
    given = os.environ.get("CC")
    for name in (given,) if given else COMPILERS:
        found = shutil.which(name)
        if found:
            return found
    return None


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """What the generated C depends on, besides the Function: the package's source files,
    CasADi's version, the compiler and its flags."""
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent.parent
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    digest.update(f"{ca.__version__} {sys.platform} {compiler()} {' '.join(FLAGS)}".encode())
    return digest.hexdigest()[:16]


def function_key(name: str, identity: tuple) -> str:
    """A Function's file name stem: the source digest, its name and its builder's arguments."""
    named = hashlib.sha256(f"{name} {identity!r}".encode()).hexdigest()[:16]
    return f"{source_digest()}-{name}-{named}"


def _library_path(folder: Path, key: str) -> Path | None:
    """The library of ``key`` in ``folder``, if there is one."""
    return next(iter(sorted(folder.glob(f"{key}-*.so"))), None)


def _load(folder: Path, key: str, load: Callable[[Path], object]) -> object:
    """``load`` of the key's library if the library is whole and ``load`` accepts it; otherwise
    the library is deleted and None returned."""
    path = _library_path(folder, key) if folder.is_dir() else None
    if path is None:
        return None
    try:
        if hashlib.sha256(path.read_bytes()).hexdigest()[:16] != path.stem.rsplit("-", 1)[1]:
            raise ValueError("corrupt")
        return load(path)
    except (OSError, RuntimeError, ValueError):
        path.unlink(missing_ok=True)
        return None


def agrees(external: ca.Function, function: ca.Function) -> bool:
    """Do two Functions of the same signature give the same outputs at a probe input (every
    entry between 0.5 and 1.5), NaNs where the other has NaNs?"""
    if external.n_in() != function.n_in() or external.n_out() != function.n_out():
        return False
    if any(external.sparsity_in(i) != function.sparsity_in(i) for i in range(function.n_in())):
        return False
    if any(external.sparsity_out(i) != function.sparsity_out(i) for i in range(function.n_out())):
        return False
    rng = np.random.default_rng(0)
    probe = [
        ca.DM(function.sparsity_in(i), rng.uniform(0.5, 1.5, function.nnz_in(i)))
        for i in range(function.n_in())
    ]
    for ours, theirs in zip(function.call(probe), external.call(probe)):
        a, b = np.asarray(ca.densify(ours)), np.asarray(ca.densify(theirs))
        if not np.array_equal(np.isnan(a), np.isnan(b)):
            return False
        finite = ~np.isnan(a)
        if not np.allclose(a[finite], b[finite], rtol=AGREEMENT, atol=0.0):
            return False
    return True


def _symbol(key: str) -> str:
    """The C name of a key's Function."""
    return "casadi_shock_" + key.replace("-", "_")


def wanted() -> list[str]:
    """The keys of the Functions this process has asked for, that the cache does not hold."""
    folder = cache_folder()
    if folder is None:
        return []
    with _LOCK:
        keys = list(_wanted)
    current = [key for key in keys if key.startswith(source_digest() + "-")]
    return [key for key in current if not folder.is_dir() or _library_path(folder, key) is None]


def compile_wanted(jobs: int | None = None) -> list[tuple[str, float]]:
    """Compile every Function of :func:`wanted` into the cache, ``jobs`` compilers at once
    (default: the CPUs); the keys compiled, each with its compile time in seconds. Libraries of
    other source digests (an older package or CasADi) are removed.

    Raises RuntimeError where there is no cache folder or no C compiler, or a compile fails.
    """
    folder, cc = cache_folder(), compiler()
    if folder is None:
        raise RuntimeError(f"the cache is off ({FOLDER_VARIABLE}=off)")
    if cc is None:
        raise RuntimeError("no C compiler found: set CC, or install cc, gcc or clang")
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob("*.so"):
        if not old.name.startswith(source_digest() + "-"):
            old.unlink(missing_ok=True)
    missing = wanted()
    with _LOCK:
        makers = {key: _wanted[key] for key in missing if key in _wanted}
    sources = {key: make() for key, make in makers.items()}
    with concurrent.futures.ThreadPoolExecutor(jobs or os.cpu_count() or 1) as pool:
        done = list(pool.map(lambda key: (key, _compile(cc, folder, key, sources[key])), sources))
    with _LOCK:  # the next compiled() call loads them
        for key in sources:
            _loaded.pop((str(folder), key), None)
    return done


def _source(functions: dict[str, ca.Function]) -> str:
    """CasADi's C for ``functions``, each under its key's name."""
    generator = ca.CodeGenerator("library.c", {"with_header": False})
    for symbol, function in functions.items():
        inputs = function.sx_in() if function.is_a("SXFunction") else function.mx_in()
        outputs = function.call(inputs)
        generator.add(ca.Function(symbol, inputs, outputs, function.name_in(), function.name_out()))
    return generator.dump()


def _compile(cc: str, folder: Path, key: str, source: str) -> float:
    """Compile one source into the folder's library of ``key``; the seconds it took."""
    import time

    began = time.perf_counter()
    with tempfile.TemporaryDirectory(dir=folder) as scratch:
        c_file, library = Path(scratch) / "function.c", Path(scratch) / "function.so"
        c_file.write_text(source)
        # relative names, so that the library's bytes do not depend on the scratch folder's
        command = [cc, *FLAGS, "-o", library.name, c_file.name, "-lm"]
        run = subprocess.run(command, capture_output=True, text=True, cwd=scratch)
        if run.returncode != 0:
            raise RuntimeError(f"{cc} failed on {key}: {run.stderr.strip().splitlines()[-1:]}")
        digest = hashlib.sha256(library.read_bytes()).hexdigest()[:16]
        os.replace(library, folder / f"{key}-{digest}.so")
    return time.perf_counter() - began
