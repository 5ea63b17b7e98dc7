"""Where the compiled kernels are cached: one cache per environment, found by every entry point.

numba's own locators key a cache by the absolute path of the source file, so the same kernels
imported from the source tree (editable install), from a colcon ``install/`` and from a
site-packages copy were three caches, and a node started from a colcon install compiled for
about 50 s on its first start. :class:`PackageCacheLocator` keys the cache by the module's path
*inside its package* (``vsr_sim_pkg/physics.py``) under one root and checks the source by its
content hash (not its mtime), so every copy of the same source shares one cache, compiled once
by ``vsr warmup`` (``scripts/setup.sh`` runs it).

A cached kernel that calls kernels of another module (the compiled episode loop calls the
physics) has that code compiled into it, and numba checks only the caller's own source. So the
stamp of every cached kernel also covers the simulator's kernel modules (:data:`SHARED_KERNELS`):
an edit to the physics invalidates every cache that may contain it.

The root is the first writable of ``$VSR_NUMBA_CACHE_DIR``, ``$NUMBA_CACHE_DIR``,
``<sys.prefix>/var/cache/vsr-numba`` (inside the virtual environment: the nodes run with its
interpreter whether they come from the venv or from a colcon build against it) and
``$XDG_CACHE_HOME/vsr-numba`` (``~/.cache``). :func:`install` must run before the first
``@njit(cache=True)`` of the project is decorated: the modules with kernels import this one
first.
"""

from __future__ import annotations

import functools
import hashlib
import os
import sys
import tempfile
from pathlib import Path

#: numba's option compiling a kernel without reference counting (its runtime, NRT): for the
#: kernels of the stepping hot path, which allocate nothing and keep no array. With it a kernel
#: neither counts its array arguments and views nor has LLVM treat each count as a call that may
#: write any memory, which kept loads in the loops: one robot's ``physics.advance`` took 25 %
#: less time, a batch of 48's 29 % (same bits). A kernel that allocates does not compile with it
#: ("NRT required"): such kernels (the pruning's selection) keep the counting, and are called
#: from these as usual.
NO_REFCOUNTS = {"_nrt": False}
#: The opposite, said explicitly on every other kernel that is not inlined. numba compiles a
#: kernel whose option is not set with the setting of the kernel being compiled when it is first
#: needed: on a cold cache, the episode loop (no runtime) compiled the pruning's selection without
#: it, which fails where the selection allocates, and ``physics.sense`` without it, which is slower
#: (0.83-0.95x as fast, called from a loop without counts, in one process); either depended on
#: which kernel happened to compile first. ``tests/test_compiled_episode.py`` checks that every
#: kernel of the project states one or the other.
WITH_REFCOUNTS = {"_nrt": True}
#: The jit option that marks a kernel's array arguments ``noalias`` (numba's own ``noalias`` flag,
#: which its parallel gufuncs use but ``@njit`` does not expose; :func:`_no_alias_option`).
NO_ALIAS_OPTION = "_vsr_noalias"


def _no_alias_option() -> dict:
    """``{NO_ALIAS_OPTION: True}`` for ``@njit``, or ``{}`` where this numba has no such flag.

    Why: in a loop over robots that writes one array and reads others, LLVM cannot tell that the
    arrays do not overlap, so it vectorizes the loop behind run-time overlap checks and, to pay
    for them, only from 24-32 robots on (8 float64 lanes, AVX-512); a batch of 16 ran scalar. With
    the arguments ``noalias`` the checks go and the loop vectorizes from 8: ``physics.advance`` of
    16 soft-spring robots took 0.43-0.49 of its time, of 48 0.76-0.85 (same bits). It is a
    promise: a kernel compiled with it must never get two arguments whose memory overlaps where
    one of them is written (distinct rows of one array are fine). Registered here, on numba's
    option table, because no public option sets the flag; without it (another numba) the
    kernels compile as before, slower, with the same results.
    """
    try:
        from numba.core import compiler, cpu, options
    except ImportError:  # pragma: no cover - numba moved its internals
        return {}
    if not (hasattr(compiler.Flags, "noalias") and hasattr(options.TargetOptions, "Mapping")):
        return {}  # pragma: no cover
    if not hasattr(cpu.CPUTargetOptions, NO_ALIAS_OPTION):
        setattr(cpu.CPUTargetOptions, NO_ALIAS_OPTION, options.TargetOptions.Mapping("noalias"))
    return {NO_ALIAS_OPTION: True}


#: The options of a kernel whose array arguments never overlap (:func:`_no_alias_option`).
NO_ALIAS = _no_alias_option()
#: The packages whose kernels this locator caches (any other code keeps numba's locators).
PACKAGES = ("vsr_sim_pkg", "vsr_controller_pkg", "vsr_evolution_pkg")
#: The kernel modules any cached kernel of the project may call (next to this file).
SHARED_KERNELS = ("physics.py", "numerics.py", "stepping.py")


def cache_roots() -> list[Path]:
    """The candidate cache roots, in order of preference."""
    roots = [os.environ.get(name) for name in ("VSR_NUMBA_CACHE_DIR", "NUMBA_CACHE_DIR")]
    out = [Path(r) for r in roots if r]
    out.append(Path(sys.prefix) / "var" / "cache" / "vsr-numba")
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    out.append(Path(xdg) / "vsr-numba")
    return out


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


_ROOT: list[Path | None] = []


def cache_root() -> Path | None:
    """The cache root in use (the first writable candidate; None: numba's own locators)."""
    if not _ROOT:
        _ROOT.append(next((r for r in cache_roots() if _writable(r)), None))
    return _ROOT[0]


def package_subpath(py_file: str) -> str | None:
    """``vsr_sim_pkg`` for ``…/vsr_sim_pkg/physics.py`` (the directory inside the package), or
    None for a file outside :data:`PACKAGES`."""
    parts = Path(os.path.abspath(py_file)).parts
    for i in range(len(parts) - 2, -1, -1):
        if parts[i] in PACKAGES:
            return os.path.join(*parts[i:-1])
    return None


@functools.cache
def _content_hash(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def source_stamp(py_file: str) -> str:
    """The cache stamp of a kernel in ``py_file``: its content and the shared kernels' content."""
    here = Path(__file__).resolve().parent
    parts = [_content_hash(py_file)] + [_content_hash(str(here / name)) for name in SHARED_KERNELS]
    return hashlib.sha256("".join(parts).encode()).hexdigest()


def _locator_class() -> type:
    from numba.core import caching

    base = getattr(caching, "UserProvidedCacheLocator", None) or caching._UserProvidedCacheLocator

    class PackageCacheLocator(base):  # type: ignore[misc, valid-type]
        """numba's user-provided-directory locator, with a package-relative subpath."""

        def __init__(self, py_func, py_file) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = str(cache_root() / package_subpath(py_file))

        def get_source_stamp(self):
            # the content, not the mtime: a copied source (colcon install) is the same source
            return source_stamp(self._py_file)

        @classmethod
        def from_function(cls, py_func, py_file):
            if cache_root() is None or package_subpath(py_file) is None:
                return None
            if not os.path.exists(py_file):
                return None
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    return PackageCacheLocator


def install() -> None:
    """Put :class:`PackageCacheLocator` first in numba's locator list (idempotent)."""
    from numba.core import caching

    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
    if any(c.__name__ == "PackageCacheLocator" for c in impl._locator_classes):
        return
    impl._locator_classes.insert(0, _locator_class())


install()
