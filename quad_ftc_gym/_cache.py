"""The package's compiled kernels and their on-disk cache (docs/design.md, "The numba cache").

Every kernel of the package is declared with :func:`kernel` instead of ``numba.njit(cache=True)``.
It compiles exactly as ``njit`` does, but its on-disk cache is this module's, which holds four
invariants that numba's own cache does not (checked against numba 0.68):

1. **Cached code that calls the threading layer starts it on load.** numba records "launch the
   threading layer" (``_reload_parfors``) in a ``parallel=True`` function's cache entry, but a
   library rebuilt from the cache forgets it, so a caller compiled in a later process against the
   cached parallel function is saved without it. A process that then loads only the caller runs
   code whose threading-layer symbols were never bound: SIGSEGV (numba issues #8578, #4807;
   fix proposed in PR #9950). Here the rule is checked on the code itself: an entry whose LLVM
   module declares a threading-layer function is saved with ``_reload_parfors``, and a rebuilt
   library carries its reload hooks again, so callers inherit them as after a fresh compile.
2. **Two processes never interleave a save.** numba picks a data file name (``<fn>.N.nbc``) from
   the index it read, without a lock, so two processes saving different signatures of one
   function at once can both pick ``N`` and leave an index that points at the other signature's
   machine code (the same family as numba #10128, #10486). Saves take an exclusive ``flock`` on
   the cache folder from reading the index to writing the data file.
3. **A data file proves what it holds.** Each one starts with a magic tag and the SHA-256 of the
   rest, which is the pickled ``(index file, index key, payload)``. A truncated, garbage or mismatched file is
   a cache miss: the kernel is recompiled and the file rewritten, never loaded.
4. **The folder is keyed by everything the machine code depends on**: every source file of the
   package (numba keys a function by its own file, but our kernels inline code from other files),
   the numba, llvmlite, numpy and Python versions, the numba settings that change code and this
   module's format version. A module whose file changed after the key was computed is compiled
   but not cached. Compiled files stay out of the installed package.

The folder is ``$QUAD_FTC_GYM_CACHE_DIR``, else ``$NUMBA_CACHE_DIR/quad_ftc_gym``, else
``$XDG_CACHE_HOME/quad_ftc_gym`` (``~/.cache/quad_ftc_gym``), then ``numba/<key>``.
``QUAD_FTC_GYM_CACHE=0`` turns the disk cache off (every process compiles its kernels).
numba's global configuration (``numba.config.CACHE_DIR``) is left alone, so other packages'
caches are not redirected.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import itertools
import os
import pickle
import sys
import types
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import llvmlite
import llvmlite.binding as ll
import numba
import numpy as np
from numba.core import caching
from numba.core.typed_passes import _reload_parfors

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: numba's atomic renames only
    fcntl = None  # type: ignore[assignment]

__all__ = ["audit", "cache_dir", "enabled", "kernel", "specialize"]

#: Bumped when the layout of a data file or of the folder key changes.
FORMAT = 2
MAGIC = b"quad-ftc-gym kernel cache v2\n"

#: Functions the threading layer binds at launch (numba.np.ufunc.parallel._launch_threads).
THREADING_SYMBOLS = frozenset(
    {
        "numba_parallel_for",
        "do_scheduling_signed",
        "do_scheduling_unsigned",
        "allocate_sched",
        "deallocate_sched",
        "get_num_threads",
        "set_num_threads",
        "get_thread_id",
        "set_parallel_chunksize",
        "get_parallel_chunksize",
        "get_sched_size",
    }
)

_PACKAGE = Path(__file__).resolve().parent


def enabled() -> bool:
    """Whether kernels are cached on disk (``QUAD_FTC_GYM_CACHE=0`` turns it off)."""
    return os.environ.get("QUAD_FTC_GYM_CACHE", "1").strip().lower() not in {"0", "false", "no", "off"}


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@functools.cache
def source_digests() -> dict[str, str]:
    """SHA-256 of every source file of the package, by path, as read once per process."""
    return {path.resolve().as_posix(): _digest(path) for path in sorted(_PACKAGE.rglob("*.py"))}


def toolchain() -> str:
    """What else the machine code depends on: versions and the numba settings that change it."""
    settings = {
        k: getattr(numba.config, k, None)
        for k in ("OPT", "BOUNDSCHECK", "DEBUGINFO_DEFAULT", "CPU_NAME", "CPU_FEATURES")
    }
    return (
        f"format {FORMAT}; numba {numba.__version__}; llvmlite {llvmlite.__version__}; numpy {np.__version__}; "
        f"{sys.version}; {sorted(settings.items())}"
    )


@functools.cache
def source_key() -> str:
    """Hex digest of every source file of the package and of the toolchain that compiles it."""
    digest = hashlib.sha256()
    for path, file_digest in source_digests().items():
        digest.update(Path(path).relative_to(_PACKAGE).as_posix().encode() + b"\0" + file_digest.encode())
    digest.update(toolchain().encode())
    return digest.hexdigest()


def _in_package(py_file: str) -> bool:
    return Path(py_file).resolve().as_posix() in source_digests()


def _unchanged(py_file: str) -> bool:
    """Whether a package file still reads as it did when :func:`source_key` was computed (a module
    imported later than the others, after an edit, would otherwise be cached under the old key)."""
    path = Path(py_file).resolve()
    return _digest(path) == source_digests()[path.as_posix()]


def source_stamp(py_file: str) -> str:
    """The stamp of a kernel's cache entries: the package's key, and for a kernel defined outside
    the package (a user's compiled law) also its own file's digest, as numba's own cache does."""
    if _in_package(py_file):
        return source_key()
    if not os.path.isfile(py_file):  # not cached (KernelCache disables it)
        return f"{source_key()}:{py_file}"
    return f"{source_key()}:{_digest(Path(py_file))}"


@functools.cache
def cache_dir() -> Path:
    """The folder this package's kernels are cached in (created on first save)."""
    root = os.environ.get("QUAD_FTC_GYM_CACHE_DIR")
    if root:
        base = Path(root)
    elif os.environ.get("NUMBA_CACHE_DIR"):
        base = Path(os.environ["NUMBA_CACHE_DIR"]) / "quad_ftc_gym"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "quad_ftc_gym"
    return base / "numba" / source_key()[:16]


@contextlib.contextmanager
def _exclusive(folder: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``folder`` (advisory ``flock``; released when the process dies)."""
    if fcntl is None:  # pragma: no cover
        yield
        return
    with open(folder / ".lock", "a+b") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _notice(message: str) -> None:
    """Tell the user (a RuntimeWarning), but never fail a compile over it: under ``-W error`` a
    warning raised out of numba's cache hooks would stop the kernel from being rebuilt."""
    try:
        warnings.warn(message, RuntimeWarning, stacklevel=3)
    except Warning:
        print(f"RuntimeWarning: {message}", file=sys.stderr)


def _uses_threading_layer(module: ll.ModuleRef) -> bool:
    return any(fn.is_declaration and fn.name in THREADING_SYMBOLS for fn in module.functions)


class _Locator(caching._CacheLocator):
    """Every kernel in :func:`cache_dir`, stamped by :func:`source_stamp`."""

    def __init__(self, py_func: Callable[..., Any]) -> None:
        self._py_file = py_func.__code__.co_filename
        self._lineno = py_func.__code__.co_firstlineno

    @classmethod
    def from_function(cls, py_func: Callable[..., Any], py_file: str) -> _Locator:
        return cls(py_func)

    def get_cache_path(self) -> str:
        return str(cache_dir())

    def get_source_stamp(self) -> str:
        return source_stamp(self._py_file)

    def get_disambiguator(self) -> str:
        return str(self._lineno)


class _CacheImpl(caching.CompileResultCacheImpl):
    _locator_classes = [_Locator]

    def __init__(self, py_func: Callable[..., Any]) -> None:
        super().__init__(py_func)
        self._locator = _Locator(py_func)  # whatever NUMBA_CACHE_LOCATOR_CLASSES says

    def reduce(self, cres: Any) -> Any:
        # Invariant 1, checked on the code: a library that links the threading layer (its own
        # parfors or a parallel callee's) must start it before it is loaded.
        if _uses_threading_layer(cres.library._final_module) and _reload_parfors not in cres.reload_init:
            cres.reload_init.append(_reload_parfors)
        return super().reduce(cres)

    def rebuild(self, target_context: Any, payload: Any) -> Any:
        cres = super().rebuild(target_context, payload)
        # numba leaves a rebuilt library's reload hooks empty (#8578); restore them, so a caller
        # compiled in this process against it inherits them as it would after a fresh compile.
        cres.library._reload_init.update(cres.reload_init)
        return cres


class _CacheFile(caching.IndexDataCacheFile):
    """numba's index and data files; a data file carries a checksum, its function and its key."""

    def save(self, key: Any, data: Any) -> None:
        """Add or replace the entry ``key``, holding the folder's lock from reading the index to
        writing the data file (invariant 2)."""
        body = pickle.dumps((self._index_name, key, self._dump(data)), protocol=pickle.HIGHEST_PROTOCOL)
        with _exclusive(Path(self._cache_path)):
            overloads = self._load_index()
            name = overloads.get(key)
            if name is None:
                taken = set(overloads.values())
                name = next(n for n in map(self._data_name, itertools.count(1)) if n not in taken)
                overloads[key] = name
                self._save_index(overloads)
            with self._open_for_write(self._data_path(name)) as f:
                f.write(MAGIC + hashlib.sha256(body).digest() + body)

    def load(self, key: Any) -> Any:
        name = self._load_index().get(key)
        if name is None:
            return None
        try:
            return self.read(name, key)
        except FileNotFoundError:  # removed while the index still names it
            return None
        except Exception as exc:
            _notice(f"quad_ftc_gym: recompiling a kernel: {exc}")
            return None

    def read(self, name: str, key: Any) -> Any:
        """The payload of data file ``name``; raises unless it is intact and holds ``key``."""
        with open(self._data_path(name), "rb") as f:
            blob = f.read()
        n = len(MAGIC)
        if blob[:n] != MAGIC or hashlib.sha256(blob[n + 32 :]).digest() != blob[n : n + 32]:
            raise ValueError(f"cache file {name} is damaged (checksum mismatch)")
        index, stored, payload = pickle.loads(blob[n + 32 :])
        if (index, stored) != (self._index_name, key):  # (a renamed copy has the same bytecode)
            raise ValueError(f"cache file {name} holds another kernel than its index entry")
        return pickle.loads(payload)

    def _load_index(self) -> dict[Any, str]:
        try:
            return super()._load_index()
        except FileNotFoundError:
            return {}
        except Exception as exc:  # truncated or garbage: start a new index
            _notice(f"quad_ftc_gym: kernel cache index {self._index_name} is damaged ({exc}); rebuilding it")
            return {}


class KernelCache(caching.FunctionCache):
    """numba's function cache with the four invariants of this module."""

    _impl_class = _CacheImpl

    def __init__(self, py_func: Callable[..., Any]) -> None:
        super().__init__(py_func)
        self._cache_file = _CacheFile(
            cache_path=self._cache_path,
            filename_base=self._impl.filename_base,
            source_stamp=self._impl.locator.get_source_stamp(),
        )
        py_file = py_func.__code__.co_filename
        if not os.path.isfile(py_file):  # defined in a notebook cell or a string: nothing to stamp
            self.disable()
        elif _in_package(py_file) and not _unchanged(py_file):
            self.disable()
            _notice(f"quad_ftc_gym: {py_func.__code__.co_filename} changed after the package was imported; "
                    f"{self._name} is compiled, not cached, in this process")  # fmt: skip

    def _load_overload(self, sig: Any, target_context: Any) -> Any:
        try:
            return super()._load_overload(sig, target_context)
        except Exception as exc:  # unreadable entry: compile instead (and overwrite it on save)
            _notice(f"quad_ftc_gym: recompiling {self._name}: {exc}")
            return None

    def _save_overload(self, sig: Any, data: Any) -> None:
        try:
            self._impl.locator.ensure_cache_path()
            super()._save_overload(sig, data)
        except OSError as exc:  # read-only or full disk: run uncached rather than fail
            _notice(f"quad_ftc_gym: cannot cache {self._name} in {self._cache_path}: {exc}")


def specialize(func: Callable[..., Any], name: str, **bindings: Any) -> Callable[..., Any]:
    """A copy of ``func`` named ``name`` whose global names ``bindings`` are rebound.

    numba resolves a kernel's globals when it compiles it, so a copy with ``_LAW = npftc_law``
    is a kernel for that law, and its new name gives it its own cache files (names and files
    are per qualified name). The copy shares the rest of ``func``'s module globals as they are now.
    """
    code = func.__code__.replace(co_name=name)
    if sys.version_info >= (3, 11):
        code = code.replace(co_qualname=name)
    missing = sorted(set(bindings) - set(code.co_names))
    if missing:
        raise ValueError(f"{func.__name__} does not use the globals {missing}")
    namespace = {**func.__globals__, **bindings} if bindings else func.__globals__
    copy = types.FunctionType(code, namespace, name, func.__defaults__, func.__closure__)
    copy.__qualname__ = name
    copy.__doc__ = func.__doc__
    return copy


def compiled_for(dispatcher: Any, *args: Any) -> Callable[..., Any]:
    """The compiled function that ``dispatcher`` (a :func:`kernel`) runs for the types of
    ``args``, loaded or compiled now if it has none.

    For Python loops that call a kernel with arguments of the same types millions of times: the
    dispatcher types every argument of every call (0.7-0.9 us for a call of a few arrays on the
    AMD EPYC of docs/benchmarks.md). The compiled function does not check its arguments: call it
    only with exactly these types (dtype, ndim, layout, writeability). A dispatcher that may not
    compile them (one given explicit signatures) is returned as it is.
    """
    try:
        return dispatcher.compile(tuple(numba.typeof(a) for a in args))
    except RuntimeError:  # "compilation disabled": it converts the arguments to its own signatures
        return dispatcher


def kernel(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(**options)`` with this module's disk cache (``cache=`` is not an option here)."""
    if "cache" in options:
        raise TypeError("kernel() caches on disk itself; drop cache=")

    def decorate(func: Callable[..., Any]) -> Any:
        dispatcher = numba.njit(**options)(func)
        if enabled():
            dispatcher._cache = KernelCache(dispatcher.py_func)
        return dispatcher

    return decorate


def audit(folder: Path | None = None) -> list[str]:
    """Problems with the cache in ``folder`` (default :func:`cache_dir`); empty when it is sound.

    Checks every data file against its checksum, its index entry, and invariant 1 (code that
    calls the threading layer is saved with numba's hook that starts it).
    """
    folder = cache_dir() if folder is None else folder
    problems = []
    for index_path in sorted(folder.glob("*.nbi")):
        base = index_path.name[: -len(".nbi")]
        cache_file = _CacheFile(str(folder), base, source_key())
        for key, name in cache_file._load_index().items():
            try:
                payload = cache_file.read(name, key)
            except Exception as exc:
                problems.append(f"{name}: {exc}")
                continue
            if len(payload) != 9:  # numba 0.68's CompileResult._reduce
                problems.append(f"{name}: a payload of {len(payload)} fields, not numba 0.68's 9")
                continue
            (_, kind, data), reload_init = payload[0], payload[7]
            bitcode = data[1] if kind == "object" else data
            if _uses_threading_layer(ll.parse_bitcode(bitcode)) and _reload_parfors not in reload_init:
                problems.append(f"{name}: calls the threading layer but does not start it on load")
    return problems
