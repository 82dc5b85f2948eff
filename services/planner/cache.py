"""The planner's part of the start-up cache (``shared/cache.py``): parsed models, compiled planners.

A process that plans with the same models as one before it skips the grammar (never even imports it),
the compilation of the domain into search code, and Python's compiler:

- :func:`load_domain` keeps a composed domain as msgpack;
- :func:`compiled_planner` keeps a :class:`~services.planner.search.Planner` as it stands after its
  construction (see below);
- :func:`compile_code` keeps the code object of a generated module, keyed by its source text and the
  Python version: the source fixes the bytecode, so this entry cannot go stale.

The first two are keyed by their inputs, the versions of the package, msgspec and Python, and the size
and modification time of every source file of the planner: an edited checkout, whose version does not
move, never reads what older code wrote.

A compiled planner is its object graph pickled, with three things made explicit because pickling alone
would get them wrong: a generated function is kept as its bytecode and rebuilt over the new program's
namespace; an object that is a module-level name of the planner or of ``shared`` (a sentinel,
``TRUE``) is kept as that name, so identity checks still hold; and the one table keyed by ``id()`` of objects (the code
generator's names for runtime values) is re-keyed,
since ids do not survive a process. tests/test_cache.py fails if a new ``id()``-keyed table appears,
and checks that behaviours (a sample over every intent and state) and enumerations come out the same
from a loaded planner as from a fresh one. Anything that
cannot be pickled (a closure) leaves the planner out of the cache.
"""

from __future__ import annotations

import builtins
import importlib
import io
import marshal
import os
import pickle
import sys
from collections.abc import Iterable, Sequence
from functools import cache
from pathlib import Path
from types import BuiltinFunctionType, CodeType, FunctionType, ModuleType
from typing import TYPE_CHECKING, Any

import msgspec

from services.planner.model import Domain, Param
from shared import cache as store
from shared.version import VERSION

if TYPE_CHECKING:
    from services.planner.search import Planner

MIN_SOURCE = 4096  # smaller generated sources compile in well under a millisecond: not worth a file
_PLANNER_DIR = Path(__file__).resolve().parent


def load_domain(*paths: str | Path) -> Domain:
    """What :func:`services.planner.io.parser.load_domain` returns for ``paths``, from the cache when
    the same files were loaded before; its errors are the parser's (and are never cached)."""
    texts = _contents(paths) if store.cache_dir() is not None else None
    if not texts:
        return _parse(paths)
    key = store.key(b"domain", _code_version(), *map(store.file_part, paths, texts))
    payload = store.get("domain", key)
    if payload is not None:
        try:
            return _decoder().decode(payload)
        except msgspec.DecodeError:
            pass  # written by a planner whose model types differ: rewritten below
    domain = _parse(paths)
    if _contents(paths) == texts:  # what was parsed is what the key names
        store.put("domain", key, msgspec.msgpack.encode(domain))
    return domain


def compile_code(source: str, filename: str) -> CodeType:
    """``compile(source, filename, "exec")``, from the cache when this source was compiled before."""
    if len(source) < MIN_SOURCE or store.cache_dir() is None:
        return compile(source, filename, "exec")
    key = store.key(b"code", sys.version.encode(), filename.encode(), source.encode())
    payload = store.get("code", key)
    if payload is not None:
        try:
            code = marshal.loads(payload)
        except (EOFError, ValueError, TypeError):
            code = None
        if isinstance(code, CodeType):
            return code
    code = compile(source, filename, "exec")
    store.put("code", key, marshal.dumps(code))
    return code


def compiled_planner(domain: Domain, objects: Iterable[Param] = ()) -> Planner:
    """``Planner(domain, objects)``, from the cache when the same domain was compiled before."""
    from services.planner.search import Planner  # not above: search imports compile, which imports us

    objects = tuple(objects)
    if store.cache_dir() is None:
        return Planner(domain, objects)
    key = store.key(b"planner", _code_version(), msgspec.msgpack.encode((domain, objects)))
    payload = store.get("planner", key)
    if payload is not None:
        try:
            return _load_planner(payload)
        except Exception:  # noqa: BLE001 - any damage the checksum missed: compiled afresh below
            pass
    planner = Planner(domain, objects)
    try:
        payload = _dump_planner(planner)
    except (pickle.PicklingError, TypeError, AttributeError, ValueError, RecursionError):
        return planner  # something in it cannot cross processes (a closure): not cached
    store.put("planner", key, payload)
    return planner


def _dump_planner(planner: Planner) -> bytes:
    ns = _namespace(planner)
    globals_by_id = _module_globals()
    names = [
        (tuple(_ID if x == id(ns.get(name)) else x for x in k), name) for k, name in _names(planner).items()
    ]
    if any(isinstance(x, int) and x > _SMALL for k, _ in names for x in k):
        # an id in a key that is not its value's: nothing here could re-key it in another process
        raise pickle.PicklingError("a code-generator key holds an id of another object")

    class Dumper(pickle.Pickler):
        def persistent_id(self, obj: Any) -> Any:
            if obj is ns:
                return ("ns",)
            return globals_by_id.get(id(obj))

        def reducer_override(self, obj: Any) -> Any:
            if isinstance(obj, FunctionType) and obj.__globals__ is ns:
                if obj.__closure__:
                    raise pickle.PicklingError(f"generated function {obj.__name__} has a closure")
                return _generated, (
                    ns,
                    marshal.dumps(obj.__code__),
                    obj.__name__,
                    obj.__defaults__,
                    obj.__kwdefaults__,
                )
            return NotImplemented

    out = io.BytesIO()
    values = {k: v for k, v in ns.items() if k != "__builtins__"}
    Dumper(out, protocol=pickle.HIGHEST_PROTOCOL).dump((planner, values, names))
    return out.getvalue()


def _load_planner(payload: bytes) -> Planner:
    ns: dict[str, Any] = {"__builtins__": builtins.__dict__}

    class Loader(pickle.Unpickler):
        def persistent_load(self, pid: Any) -> Any:
            if pid == ("ns",):
                return ns
            module, name = pid
            return getattr(sys.modules.get(module) or importlib.import_module(module), name)

    planner, values, names = Loader(io.BytesIO(payload)).load()
    ns.update(values)
    table = _names(planner)
    table.clear()
    table.update({tuple(id(ns[name]) if x == _ID else x for x in k): name for k, name in names})
    return planner


_ID = "\0id"  # stands for id(the value a code-generator name is bound to) in a pickled key
_SMALL = 2**32  # object ids (addresses) are above; the other numbers in keys (positions) far below


def _namespace(planner: Planner) -> dict[str, Any]:
    (program,) = planner._programs.values()  # a new planner has compiled one program
    return program.gen.ns


def _names(planner: Planner) -> dict[tuple, str]:
    (program,) = planner._programs.values()
    return program.gen._names


def _generated(
    ns: dict[str, Any], code: bytes, name: str, defaults: tuple | None, kwdefaults: dict | None
) -> FunctionType:
    fn = FunctionType(marshal.loads(code), ns, name, defaults)
    fn.__kwdefaults__ = kwdefaults
    return fn


def _module_globals() -> dict[int, tuple[str, str]]:
    """Every module-level object of the planner and of ``shared`` that pickling would copy, by id."""
    plain = (ModuleType, type, FunctionType, BuiltinFunctionType, int, float, str, bytes, bool, type(None))
    out: dict[int, tuple[str, str]] = {}
    for module_name, module in list(sys.modules.items()):
        if module is None or not f"{module_name}.".startswith(("shared.", "services.planner.")):
            continue
        for name, value in list(vars(module).items()):
            if not isinstance(value, plain) and not name.startswith("__"):
                out.setdefault(id(value), (module_name, name))
    return out


def _parse(paths: Sequence[str | Path]) -> Domain:
    from services.planner.io.parser import load_domain as parse_and_compose  # the grammar: only on a miss

    return parse_and_compose(*paths)


def _contents(paths: Sequence[str | Path]) -> list[bytes] | None:
    try:
        return [Path(p).read_bytes() for p in paths]
    except OSError:
        return None  # the parser names the unreadable file


@cache
def _decoder() -> msgspec.msgpack.Decoder:
    return msgspec.msgpack.Decoder(Domain)


def _code_version() -> bytes:
    """What decides how files become a domain and a domain a planner, besides the files themselves."""
    return store.key(
        VERSION.encode(), msgspec.__version__.encode(), sys.version.encode(), _planner_fingerprint()
    )


@cache
def _planner_fingerprint() -> bytes:
    """Path, size and modification time of every source file of the planner package."""
    out = []
    for folder, subfolders, files in os.walk(_PLANNER_DIR):
        subfolders[:] = sorted(d for d in subfolders if d != "__pycache__")
        for name in sorted(files):
            if name.endswith((".py", ".lark")):
                path = os.path.join(folder, name)
                st = os.stat(path)
                out.append(f"{path}\0{st.st_size}\0{st.st_mtime_ns}")
    return "\n".join(out).encode()
