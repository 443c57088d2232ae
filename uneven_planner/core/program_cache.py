"""Programs traced once, exported (``jax.export``) to disk and loaded on later starts.

Starting the planner from JAX's persistent compilation cache still traces and lowers every
program (Python running the model's code, ~15 s of a ~20 s warm-up on these 2 cores); the
cache only skips XLA's compile. A :class:`Program` also skips the tracing: on its first call
for an input signature it looks for the StableHLO that an earlier process exported for that
signature and loads it; only a missing entry is traced (and logged, with the reason) and
written for the next start. XLA then compiles the loaded module, from the persistent cache
when it holds it. A Program starts loading and compiling its configuration's entries as
soon as it exists and a directory is set (at ``configure_caches`` for the module-level ones),
two at a time on background threads, so that the programs of a planner load side by side
while the process goes on (imports, the node, the first calls). ``ahead(*args)`` does the
same for a signature before its first call (traced, or loaded, and compiled on those threads;
the call waits for it): on a cold start one program's tracing, which holds the GIL, then
runs beside another's compile, which does not. Inside another function's trace a Program is
its function: it may be called from jitted code and from Python alike.

An entry's key holds the function's name, what it closes over (``statics``: configuration
values and arrays), the input signature (tree structure, shapes, dtypes, weak types), every
source file of ``core``, the JAX and jaxlib versions, the backend and the x64 flag. A
change to any of them is a miss, never a stale program; when a program is written, its
entries of other code (or another JAX) are deleted, those of other configurations kept.
Without a directory (the default, or ``configure_caches('none')``) a Program is a plain
``jax.jit``. Every Program compiles with ``compiler_options()``.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
import hashlib
import logging
from pathlib import Path
import pickle
from typing import Any, Callable, Optional
import weakref

import jax
from jax import export
import jaxlib
import numpy as np

LOG = logging.getLogger(__name__)
DEFAULT_CACHE_DIR = Path('~/.cache/uneven_planner/jax')
SUFFIX = '.jaxexp'
CORE_ROOT = Path(__file__).resolve().parent  # every Program's code lives in core

_directory: Optional[Path] = None
_source_digest: Optional[str] = None
_loader: Optional[ThreadPoolExecutor] = None  # background loads, made on first use
LOAD_THREADS = 2
counts = {'loaded': 0, 'traced': 0}  # signatures loaded from disk / traced, this process
_programs: 'weakref.WeakSet[Program]' = weakref.WeakSet()  # made so far, for configure_caches


def compiler_options() -> dict:
    """XLA options of every Program's compile, for the default backend.

    On the CPU, XLA's fusion emitters (MLIR) took twice as long as the LLVM ones to compile
    the GD step and ranking (15 s against 8.6 s of CPU for the step) for run times no faster
    on these 2 cores. Other backends keep XLA's defaults (not measured).
    """
    return {'xla_cpu_use_fusion_emitters': False} if jax.default_backend() == 'cpu' else {}


def configure_caches(setting: str) -> Optional[Path]:
    """Keep programs and compiled executables under ``setting``; return the directory.

    '' uses ~/.cache/uneven_planner/jax, 'none' keeps nothing (every start traces and
    compiles). Exported programs go to its ``programs`` folder, JAX's persistent
    compilation cache (every executable, however fast it compiled) to the directory itself.
    """
    global _directory
    if setting.strip().lower() == 'none':
        _directory = None
        return None
    cache = Path(setting or DEFAULT_CACHE_DIR).expanduser()
    (cache / 'programs').mkdir(parents=True, exist_ok=True)
    jax.config.update('jax_compilation_cache_dir', str(cache))
    jax.config.update('jax_persistent_cache_min_compile_time_secs', 0.0)
    jax.config.update('jax_persistent_cache_min_entry_size_bytes', -1)
    _directory = cache / 'programs'
    for program in list(_programs):  # those made at import start loading now
        program.prefetch()
    return cache


def _package_digest() -> str:
    """sha256 of every .py file of ``core`` (which imports nothing else of the package)."""
    global _source_digest
    if _source_digest is None:
        digest = hashlib.sha256()
        for path in sorted(CORE_ROOT.rglob('*.py')):
            digest.update(str(path.relative_to(CORE_ROOT)).encode())
            digest.update(path.read_bytes())
        _source_digest = digest.hexdigest()
    return _source_digest


def _digest(value: Any) -> str:
    """sha256 of a pytree of arrays and values with faithful reprs (frozen dataclasses)."""
    leaves, treedef = jax.tree.flatten(value)
    digest = hashlib.sha256(str(treedef).encode())
    for leaf in leaves:
        if isinstance(leaf, (np.ndarray, jax.Array)):
            array = np.asarray(leaf)
            digest.update(f'{array.dtype}{array.shape}'.encode())
            digest.update(np.ascontiguousarray(array).tobytes())
        else:
            digest.update(repr(leaf).encode())
    return digest.hexdigest()


def _environment() -> str:
    """What else a lowered program depends on: versions, backend, precision."""
    return (f'jax {jax.__version__} jaxlib {jaxlib.__version__} {jax.default_backend()} '
            f'x64 {jax.config.read("jax_enable_x64")}')


class Program:
    """``jax.jit(fn)`` whose lowered programs are kept on disk, one per input signature.

    ``fn`` takes and returns pytrees of arrays; everything else it uses must be in
    ``statics`` (hashed into the key), since a loaded program never runs ``fn``.
    """

    def __init__(self, fn: Callable[..., Any], name: str, statics: Any = ()) -> None:
        """Wrap ``fn``; ``name`` names its files, ``statics`` what it closes over."""
        self._fn = fn
        self._jitted = jax.jit(fn, compiler_options=compiler_options())
        self._name = name
        self._statics = _digest(statics)
        self._calls: dict[Any, tuple[Callable[..., Any], Any]] = {}
        self._pending: dict[Path, Future] = {}  # entries loading in the background
        self._ahead: dict[Any, Future] = {}  # signatures prepared ahead (``ahead``)
        self._prefetched: set[Path] = set()
        _programs.add(self)
        self.prefetch()

    def prefetch(self) -> None:
        """Start loading this configuration's kept entries in the background (a directory set)."""
        if _directory is None:
            return
        for path in sorted(_directory.glob(f'{self._prefix()}-*{SUFFIX}')):
            if path not in self._prefetched:
                self._prefetched.add(path)
                self._pending[path] = _pool().submit(_load, path)

    def __call__(self, *args: Any) -> Any:
        """Run the program for these arguments (tracing or loading it on a new signature).

        Called inside another function's trace (an argument is a tracer), it is ``fn``
        itself: the enclosing program holds its operations.
        """
        leaves, treedef = jax.tree.flatten(args)
        if any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
            return self._fn(*args)  # jit's compiler options are for top-level programs only
        if self._ahead:
            signature = _signature(treedef, leaves)
            ahead = self._ahead.get(signature)
            if ahead is not None:
                ahead.result()  # its error, if it failed, is this call's
                self._ahead.pop(signature, None)
        if _directory is None:
            return self._jitted(*args)
        return self._run(treedef, leaves)

    def ahead(self, *args: Any) -> None:
        """Prepare the program for these arguments' signature on a background thread.

        Traced (or loaded) and compiled as a first call would, while the caller goes on; the
        first call of that signature waits for it. Without a directory the jitted function
        runs once on ``args`` (its result dropped), which is what fills jit's cache. A
        signature already prepared or called is left alone.
        """
        leaves, treedef = jax.tree.flatten(args)
        signature = _signature(treedef, leaves)
        if signature in self._ahead or signature in self._calls:
            return
        if _directory is None:
            self._ahead[signature] = _pool().submit(
                lambda: jax.block_until_ready(self._jitted(*args)))
        else:
            self._ahead[signature] = _pool().submit(self._entry, treedef, leaves)

    def _run(self, treedef: Any, leaves: list) -> Any:
        """Run the kept program of this signature."""
        call, out_tree = self._entry(treedef, leaves)
        return jax.tree.unflatten(out_tree, call(*leaves))

    def _entry(self, treedef: Any, leaves: list) -> tuple[Callable[..., Any], Any]:
        """(compiled call, output tree) of this signature, loaded or exported if new."""
        signature = _signature(treedef, leaves)
        entry = self._calls.get(signature)
        if entry is None:
            avals = tuple(jax.ShapeDtypeStruct(t.shape, t.dtype, weak_type=t.weak_type)
                          for t in map(jax.typeof, leaves))
            entry = self._calls[signature] = self._load_or_export(treedef, avals)
        return entry

    def signatures(self) -> int:
        """How many input signatures this Program has been traced or loaded for."""
        return len(self._calls) if _directory is not None else self._jitted._cache_size()

    def _prefix(self) -> str:
        """The start of this Program's entry names: its name, the code's and statics' keys."""
        code = hashlib.sha256(f'{_package_digest()} {_environment()}'.encode()).hexdigest()
        return f'{self._name}-{code[:16]}-{self._statics[:16]}'

    def _load_or_export(self, treedef: Any, avals: tuple) -> tuple[Callable[..., Any], Any]:
        """(compiled call of the exported program, output tree) for one input signature."""
        shapes = [(a.shape, str(a.dtype), a.weak_type) for a in avals]
        signature = _digest((self._statics, str(treedef), shapes))
        path = _directory / f'{self._prefix()}-{signature[:16]}{SUFFIX}'
        pending = self._pending.pop(path, None)
        if pending is not None and pending.cancel():
            pending = None  # still queued behind others: load it here, now
        try:
            loaded = _load(path) if pending is None else pending.result()
            counts['loaded'] += 1
            return loaded
        except FileNotFoundError:
            reason = 'no exported program for this code, configuration and shapes'
        except Exception as error:  # noqa: B902 - an unreadable entry is traced again
            reason = f'the exported program could not be loaded ({type(error).__name__})'
        LOG.info('tracing %s: %s', self._name, reason)
        counts['traced'] += 1
        out_tree = []

        def flat(*leaves: Any) -> list:
            outputs, tree = jax.tree.flatten(self._fn(*jax.tree.unflatten(treedef, leaves)))
            out_tree.append(tree)
            return outputs

        exported = export.export(jax.jit(flat))(*avals)
        _write(path, {'exported': exported.serialize(), 'out_tree': out_tree[0]},
               self._name, path.name.split('-')[1])
        return _compiled(exported), out_tree[0]


def _pool() -> ThreadPoolExecutor:
    """The background threads that load and prepare programs, made on first use."""
    global _loader
    _loader = _loader or ThreadPoolExecutor(LOAD_THREADS, 'program_cache')
    return _loader


def _signature(treedef: Any, leaves: list) -> tuple:
    """A call's input signature: the tree and each leaf's (shape, dtype, weak type)."""
    return treedef, tuple(map(_aval_key, leaves))


def _compiled(exported: export.Exported) -> Callable[..., Any]:
    """The exported program compiled for its input signature (the persistent cache's, if held)."""
    return jax.jit(exported.call, compiler_options=compiler_options()).lower(
        *exported.in_avals).compile()


def _load(path: Path) -> tuple[Callable[..., Any], Any]:
    """(compiled call, output tree) of a kept entry; raises as reading or loading it fails."""
    with open(path, 'rb') as file:
        stored = pickle.load(file)
    return _compiled(export.deserialize(stored['exported'])), stored['out_tree']


def _aval_key(leaf: Any) -> tuple:
    """(shape, dtype, weak type) of an argument, as ``jax.typeof`` says, at a call's cost.

    NumPy and JAX arrays answer directly (a third of a 0.6 ms attitude call went to
    ``jax.typeof`` on every leaf); anything else asks JAX.
    """
    if isinstance(leaf, np.ndarray):
        return leaf.shape, leaf.dtype, False
    if isinstance(leaf, jax.Array):
        return leaf.shape, leaf.dtype, leaf.weak_type
    aval = jax.typeof(leaf)
    return aval.shape, aval.dtype, aval.weak_type


def _write(path: Path, stored: dict, name: str, code: str) -> None:
    """Write an entry atomically; delete the program's entries of other code or JAX."""
    temporary = path.with_suffix('.tmp')
    try:
        with open(temporary, 'wb') as file:
            pickle.dump(stored, file)
        temporary.replace(path)
        for old in path.parent.glob(f'{name}-*{SUFFIX}'):
            if old.name.split('-')[1] != code:
                old.unlink(missing_ok=True)
    except OSError as error:
        LOG.warning('could not keep the exported program %s: %s', path.name, error)
