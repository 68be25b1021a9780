"""The Functions a solve evaluates most, as generated C compiled once and kept on disk.

Optional: without a compiled Function CasADi's virtual machine evaluates it, to the same numbers.
Where the cache holds one its builder is not called, so a library is found by its name alone
(:func:`function_key`, :data:`LIBRARY`); the docs' numerics page says how it is keyed and checked.
"""

from __future__ import annotations

import collections
import functools
import hashlib
import os
import re
import shlex
import shutil
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

#: The cache folder (default: the user's cache folder, by platformdirs); "off": no cache.
FOLDER_VARIABLE = "CASADI_SHOCK_CACHE"
#: The C compiler: $CC (a command, which may hold options), else the first of these on the PATH.
COMPILERS = ("cc", "gcc", "clang")
#: -O1: near -O2's speed, compiled faster; no fused multiply-adds, which the virtual machine
#: does not make either.
FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")
#: Functions remembered for the next compile_wanted(): the most recent ones.
REMEMBERED = 256
#: A library's file name: digest, Function name, its key's hash, the library's SHA-256. Only
#: files of this form are loaded or removed: the folder may hold others.
LIBRARY = re.compile(r"^[0-9a-f]{16}-\w+-[0-9a-f]{16}-[0-9a-f]{16}\.so$")
#: Scratch folders of compiles, and how old one must be to be taken for a killed compile's.
SCRATCH = "scratch-"
SCRATCH_AGE = 3600.0

_LOCK = threading.Lock()
#: (folder, key) -> what was loaded from the key's library (None: nothing, or it was refused).
_loaded: dict[tuple[str, str], object] = {}
#: key -> the Functions its library is to hold, by their C names.
_wanted: collections.OrderedDict[str, dict[str, ca.Function]] = collections.OrderedDict()


def compiled(name: str, build: Callable[[], ca.Function], *identity) -> ca.Function:
    """The Function ``build()`` makes (called ``name``): the cache's compiled one, ``build`` not
    called, where it holds it; else ``build()``'s, remembered for :func:`compile_wanted`.

    ``identity``: what the graph depends on besides the package's source (the builder's arguments
    and the module constants it reads)."""
    key = function_key(name, identity)
    symbol = _symbol(key)
    found = _library(key, lambda path: ca.external(symbol, str(path)))
    if found is not None:
        return found
    function = build()
    remember(key, {symbol: function})
    return function


def compiled_together(
    names: tuple[str, ...], build: Callable[[], tuple[ca.Function, ...]], *identity
) -> tuple[ca.Function, ...]:
    """:func:`compiled` for Functions one builder makes together (``names``, in its order):
    ``build`` is called once, and only where the cache does not hold them all."""
    built = functools.cache(build)
    return tuple(compiled(name, lambda i=i: built()[i], *identity) for i, name in enumerate(names))


def compiled_library(name: str, identity: tuple) -> Path | None:
    """The path of the cache's library of ``name`` and ``identity``, or None: for an nlpsol, which
    CasADi loads by its Functions' own names (given by :func:`remember`)."""
    return _library(function_key(name, identity), lambda path: path)


def remember(key: str, functions: dict[str, ca.Function]) -> None:
    """Ask for a library of ``key`` holding ``functions`` (by their C names) at the next
    :func:`compile_wanted`; the most recent REMEMBERED are kept."""
    if cache_folder() is None:
        return
    with _LOCK:
        _wanted[key] = functions
        _wanted.move_to_end(key)
        while len(_wanted) > REMEMBERED:
            _wanted.popitem(last=False)


def _library(key: str, load: Callable[[Path], object]):
    """What ``load`` makes of the key's library: None where the cache has none or is off, or
    the library is corrupt or does not load (then it is deleted)."""
    folder = cache_folder()
    if folder is None:
        return None
    with _LOCK:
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


def compiler() -> list[str] | None:
    """The C compiler's command (``$CC`` split as a shell would, its program found on the
    PATH), or None."""
    given = shlex.split(os.environ.get("CC", ""))
    for command in [given] if given else [[name] for name in COMPILERS]:
        found = shutil.which(command[0])
        if found:
            return [found, *command[1:]]
    return None


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """What the generated C depends on besides the Function: the package's source, the versions of
    CasADi, numpy and scipy, the platform and the flags (not the compiler: a cache may be used
    where there is none)."""
    import scipy  # the package alone, which ambiance imports anyway

    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent.parent
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    versions = f"{ca.__version__} {np.__version__} {scipy.__version__}"
    digest.update(f"{versions} {sys.platform} {' '.join(FLAGS)}".encode())
    return digest.hexdigest()[:16]


def function_key(name: str, identity: tuple) -> str:
    """A Function's file name stem: the source digest, its name, and a hash of ``identity``."""
    named = hashlib.sha256(f"{name} {identity!r}".encode()).hexdigest()[:16]
    return f"{source_digest()}-{name}-{named}"


def _libraries(folder: Path, key: str) -> list[Path]:
    """The key's libraries in ``folder``: regular files named as :data:`LIBRARY` says."""
    return sorted(p for p in folder.glob(f"{key}-*.so") if LIBRARY.match(p.name) and p.is_file())


def _load(folder: Path, key: str, load: Callable[[Path], object]) -> object:
    """``load`` of the key's first library that is whole and loads (None: none); the others tried
    are deleted where the folder allows."""
    try:
        candidates = _libraries(folder, key) if folder.is_dir() else []
    except OSError:
        return None
    for path in candidates:
        try:
            data = path.read_bytes()
        except OSError:  # unreadable now (no file descriptors left, say): not known to be bad
            continue
        try:
            if hashlib.sha256(data).hexdigest()[:16] != path.stem.rsplit("-", 1)[1]:
                raise ValueError("corrupt")
            return load(path)
        except (RuntimeError, ValueError):
            _remove(path)
    return None


def _remove(path: Path) -> None:
    """Delete a file if the folder allows; a read-only cache keeps it (and is not loaded)."""
    try:
        path.unlink(missing_ok=True)
    except OSError:
        pass


def _symbol(key: str) -> str:
    """The C name of a key's Function."""
    return "casadi_shock_" + key.replace("-", "_")


def wanted() -> list[str]:
    """The keys this process asked for, of this source digest, that the cache does not hold."""
    folder = cache_folder()
    if folder is None:
        return []
    with _LOCK:
        keys = [key for key in _wanted if key.startswith(source_digest() + "-")]
    try:
        return [key for key in keys if not folder.is_dir() or not _libraries(folder, key)]
    except OSError:
        return keys


def check_compilable() -> tuple[Path, list[str]]:
    """The cache folder and the compiler's command; RuntimeError where either is missing."""
    folder, cc = cache_folder(), compiler()
    if folder is None:
        raise RuntimeError(f"the cache is off ({FOLDER_VARIABLE}=off)")
    if cc is None:
        raise RuntimeError("no C compiler found: set CC, or install cc, gcc or clang")
    return folder, cc


def compile_wanted(
    jobs: int | None = None, progress: Callable[[int, int], None] | None = None
) -> list[tuple[str, float]]:
    """Compile every Function of :func:`wanted` into the cache, each library checked against its
    Function before it is moved into place; other source digests' libraries and killed compiles'
    scratch folders are removed first.

    Parameters
    ----------
    jobs
        Compilers at once (default: ``CASADI_SHOCK_COMPILE_JOBS``'s number, else the CPUs; see
        :func:`~casadi_shock.numerics.libraries.compile_jobs`).
    progress
        Called, in this thread, as ``progress(done, total)``: with 0 once the libraries to
        compile are known, then as each is in place (not at all where there is nothing to do).

    Returns
    -------
    list of (str, float)
        The keys compiled, each with its compile time in seconds.

    Raises
    ------
    RuntimeError
        Where there is no cache folder or no C compiler, ``CASADI_SHOCK_COMPILE_JOBS`` is not a
        positive whole number, the folder cannot be written, or a compile fails or gives a
        library that does not load or agree (the compiles not yet begun are then dropped).
    ProblemError
        Where ``jobs`` is not a positive whole number.
    """
    from casadi_shock.numerics import libraries  # here: a solve that loads the cache has no use for it

    return libraries.compile_libraries(jobs, progress)
