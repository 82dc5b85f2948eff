"""The start-up cache: used on a second load, never stale, never trusted when damaged, never a failure."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
import types
from pathlib import Path

import pytest

from services.planner import behaviour as B
from services.planner import cache
from services.planner.behaviour.enumeration import state_space
from services.planner.errors import HddlError
from services.planner.io import parser
from services.planner.model import Atom, Param, Subtask
from services.planner.program import Program
from services.planner.search import Planner
from shared import cache as store

ROOT = Path(__file__).resolve().parents[1]

DOMAIN = """
(define (domain d) (:requirements :typing :hierarchy)
  (:types box)
  (:predicates (closed ?b - box) (opened ?b - box))
  (:task open-all :parameters ())
  (:method one :parameters (?b - box) :task (open-all)
    :precondition (closed ?b)
    :ordered-subtasks (and (open ?b)))
  (:action open :parameters (?b - box) :precondition (closed ?b)
    :effect (and (not (closed ?b)) (opened ?b))))
"""
BOXES = (Param("b1", "box"), Param("b2", "box"))


@pytest.fixture(autouse=True)
def cache_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("SAR_CACHE_DIR", str(folder))
    return folder


@pytest.fixture
def model(tmp_path: Path) -> Path:
    path = tmp_path / "boxes.hddl"
    path.write_text(DOMAIN)
    return path


def counted(fn, refuse: bool = False):
    """``fn`` counting its calls in ``.calls`` (with ``refuse``, every call fails); a plain function, so
    it also stands in for a method."""

    def wrapper(*args, **kwargs):
        wrapper.calls += 1
        if refuse:
            raise AssertionError("called although the cache should have answered")
        return fn(*args, **kwargs)

    wrapper.calls = 0
    return wrapper


def entries(folder: Path, kind: str) -> list[Path]:
    return sorted(folder.glob(f"{kind}-*"))


# ---- parsed domains ---------------------------------------------------------------------------------


def test_a_domain_is_parsed_once_then_read_from_the_cache(model, cache_folder, monkeypatch):
    parsed = counted(parser.load_domain)
    monkeypatch.setattr(parser, "load_domain", parsed)
    first = cache.load_domain(model)
    assert parsed.calls == 1 and len(entries(cache_folder, "domain")) == 1
    monkeypatch.setattr(parser, "load_domain", counted(parser.load_domain, refuse=True))
    assert cache.load_domain(model) == first == parser.parse_domain(DOMAIN, str(model))


def test_the_shipped_models_read_back_equal_to_a_fresh_parse():
    fresh = parser.load_domain(*B.MODELS)
    cache.load_domain(*B.MODELS)
    assert cache.load_domain(*B.MODELS) == fresh


def test_changing_a_model_file_invalidates_its_entry(model, monkeypatch):
    first = cache.load_domain(model)
    model.write_text(DOMAIN.replace("open-all", "open-every"))
    parsed = counted(parser.load_domain)
    monkeypatch.setattr(parser, "load_domain", parsed)
    second = cache.load_domain(model)
    assert parsed.calls == 1
    assert [t.name for t in first.tasks] == ["open-all"] and [t.name for t in second.tasks] == ["open-every"]


def test_a_new_version_does_not_read_what_the_old_one_wrote(model, monkeypatch):
    cache.load_domain(model)
    monkeypatch.setattr(cache, "VERSION", "9.9.9")
    parsed = counted(parser.load_domain)
    monkeypatch.setattr(parser, "load_domain", parsed)
    cache.load_domain(model)
    assert parsed.calls == 1


def test_an_edited_planner_source_does_not_read_what_the_old_code_wrote(model, monkeypatch):
    cache.load_domain(model)
    monkeypatch.setattr(cache, "_planner_fingerprint", lambda: b"other sources")
    parsed = counted(parser.load_domain)
    monkeypatch.setattr(parser, "load_domain", parsed)
    cache.load_domain(model)
    assert parsed.calls == 1


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty"])
def test_a_damaged_entry_is_ignored_and_rewritten(model, cache_folder, monkeypatch, damage):
    expected = cache.load_domain(model)
    (entry,) = entries(cache_folder, "domain")
    data = entry.read_bytes()
    entry.write_bytes(
        {
            "truncate": data[: len(data) // 2],
            "flip": data[:-10] + bytes(b ^ 0xFF for b in data[-10:]),
            "garbage": os.urandom(len(data)),
            "empty": b"",
        }[damage]
    )
    parsed = counted(parser.load_domain)
    monkeypatch.setattr(parser, "load_domain", parsed)
    assert cache.load_domain(model) == expected
    assert parsed.calls == 1
    assert entry.read_bytes() == data  # rewritten whole
    monkeypatch.setattr(parser, "load_domain", counted(parser.load_domain, refuse=True))
    assert cache.load_domain(model) == expected


def test_errors_are_the_parsers_and_are_not_cached(tmp_path, cache_folder):
    bad = tmp_path / "bad.hddl"
    bad.write_text("(define (domain d) (:action")
    with pytest.raises(HddlError) as err:
        cache.load_domain(bad)
    assert "bad.hddl" in str(err.value.diagnostics[0])
    with pytest.raises(HddlError) as err:
        cache.load_domain(tmp_path / "missing.hddl")
    assert "cannot read file" in str(err.value.diagnostics[0])
    assert entries(cache_folder, "domain") == []


def test_an_unusable_folder_only_costs_the_cache(model, tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("SAR_CACHE_DIR", str(blocker / "cache"))
    assert cache.load_domain(model) == parser.parse_domain(DOMAIN, str(model))
    assert blocker.read_text() == "not a folder"


def test_a_folder_others_can_write_to_is_not_used(model, cache_folder):
    cache_folder.mkdir(mode=0o777)
    cache_folder.chmod(0o777)  # entries hold code that is run: another user must not plant them
    assert cache.load_domain(model) == parser.parse_domain(DOMAIN, str(model))
    assert list(cache_folder.iterdir()) == []


def test_a_new_folder_is_private(model, cache_folder):
    cache.load_domain(model)
    assert cache_folder.stat().st_mode & 0o777 == 0o700


def test_an_empty_cache_dir_setting_turns_the_cache_off(model, tmp_path, monkeypatch):
    monkeypatch.setenv("SAR_CACHE_DIR", "")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    cache.load_domain(model)
    B.BehaviourPlanner(cache.load_domain(*B.MODELS), lexicon=B.load_lexicon())
    assert store.cache_dir() is None and not (tmp_path / "xdg").exists()


def test_the_folder_defaults_to_the_xdg_cache(monkeypatch, tmp_path):
    monkeypatch.delenv("SAR_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert store.cache_dir() == tmp_path / "sar"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert store.cache_dir() == tmp_path / ".cache" / "sar"


# ---- compiled planners ------------------------------------------------------------------------------


def test_a_planner_is_compiled_once_then_loaded(model, cache_folder, monkeypatch):
    domain = cache.load_domain(model)
    cache.compiled_planner(domain, BOXES)
    assert len(entries(cache_folder, "planner")) == 1
    monkeypatch.setattr(Program, "__init__", counted(Program.__init__, refuse=True))
    loaded = cache.compiled_planner(domain, BOXES)
    result = loaded.solve([Atom("closed", ("b2",))], [Subtask("t", "open-all")])
    assert [(s.name, s.args) for s in result.plan.steps] == [("open", ("b2",))]


def test_a_changed_domain_compiles_a_new_planner(model, monkeypatch):
    cache.compiled_planner(cache.load_domain(model))
    model.write_text(DOMAIN.replace("(opened ?b))))", "(opened ?b) (closed ?b))))"))
    built = counted(Program.__init__)
    monkeypatch.setattr(Program, "__init__", built)
    cache.compiled_planner(cache.load_domain(model))
    assert built.calls == 1


def test_a_damaged_planner_entry_is_compiled_afresh(model, cache_folder, monkeypatch):
    domain = cache.load_domain(model)
    cache.compiled_planner(domain, BOXES)
    (entry,) = entries(cache_folder, "planner")
    data = bytearray(entry.read_bytes())
    data[-20] ^= 0xFF
    entry.write_bytes(bytes(data))
    built = counted(Program.__init__)
    monkeypatch.setattr(Program, "__init__", built)
    planner = cache.compiled_planner(domain, BOXES)
    assert built.calls == 1
    assert planner.solve([Atom("closed", ("b1",))], [Subtask("t", "open-all")]).plan is not None


def test_behaviours_from_a_loaded_planner_are_those_of_a_fresh_one():
    domain = cache.load_domain(*B.MODELS)
    lexicon = B.load_lexicon()
    fresh = B.BehaviourPlanner(domain, lexicon=lexicon)  # compiles and writes the entry
    loaded = B.BehaviourPlanner(domain, lexicon=lexicon)
    assert loaded.planner is not fresh.planner
    states = list(state_space(fresh, B.load_situations(), None))[::40]
    assert len(states) > 100
    for intent, state in states:
        for seed in (None, 7):
            outcomes = []
            for bp in (fresh, loaded):
                try:
                    outcomes.append(bp.plan(intent, state, seed))
                except B.BehaviourError as err:
                    outcomes.append(str(err))
            assert outcomes[0] == outcomes[1], (intent, state, seed)
        tasks, facts = fresh._intent_tasks(intent), fresh.facts(state, intent)
        assert list(fresh.planner.enumerate(facts, tasks, limit=20)) == list(
            loaded.planner.enumerate(facts, tasks, limit=20)
        )


def _id_keyed_tables(root: object) -> set[str]:
    """Paths of the dicts under ``root`` that have object ids among their keys."""
    ids: set[int] = set()
    seen: set[int] = set()
    tables: dict[str, dict] = {}
    stack: list[tuple[object, str]] = [(root, "planner")]
    atoms = (str, bytes, int, float, bool, type(None), type, types.FunctionType, types.BuiltinFunctionType)
    while stack:
        obj, path = stack.pop()
        if id(obj) in seen or isinstance(obj, atoms):
            continue
        seen.add(id(obj))
        ids.add(id(obj))
        if isinstance(obj, dict):
            tables[path] = obj
            stack.extend((v, f"{path}[]") for v in obj.values())
            stack.extend((k, f"{path}.key") for k in obj)
        elif isinstance(obj, list | tuple | set | frozenset):
            stack.extend((v, f"{path}[]") for v in obj)
        else:
            fields = [*getattr(type(obj), "__struct_fields__", ()), *getattr(obj, "__dict__", {})]
            for cls in type(obj).__mro__:
                fields += [s for s in getattr(cls, "__slots__", ()) if hasattr(obj, s)]
            stack.extend((getattr(obj, f), f"{path}.{f}") for f in fields)

    def has_id(key: object) -> bool:
        return key in ids if isinstance(key, int) else isinstance(key, tuple) and any(map(has_id, key))

    return {path for path, table in tables.items() if any(map(has_id, table))}


def test_the_cache_knows_every_table_keyed_by_object_ids():
    # ids do not survive a process: the cache re-keys exactly this one. A new one here
    # needs the same treatment in services/planner/cache.py before a loaded planner can be trusted.
    planner = Planner(cache.load_domain(*B.MODELS))
    assert _id_keyed_tables(planner) == {
        "planner._programs[].gen._names",
    }


# ---- generated code and TOML ------------------------------------------------------------------------


def test_generated_code_is_compiled_once(cache_folder, monkeypatch):
    source = "\n".join(f"def f{i}(x):\n    return x + {i}" for i in range(400))
    first = cache.compile_code(source, "<sar-planner>")
    monkeypatch.setattr(cache, "compile", counted(compile, refuse=True), raising=False)
    second = cache.compile_code(source, "<sar-planner>")
    assert second == first
    ns: dict = {}
    exec(second, ns)
    assert ns["f399"](1) == 400
    monkeypatch.undo()
    monkeypatch.setenv("SAR_CACHE_DIR", str(cache_folder))
    assert cache.compile_code("x = 1", "<small>") is not None  # small sources are compiled, not stored
    assert len(entries(cache_folder, "code")) == 1


def test_toml_is_parsed_once_and_reads_back_equal(cache_folder, monkeypatch):
    lexicon = ROOT / "hddl" / "lexicon.toml"
    with open(lexicon, "rb") as f:
        expected = tomllib.load(f)
    assert store.load_toml(lexicon) == expected
    monkeypatch.setattr(tomllib, "loads", counted(tomllib.loads, refuse=True))
    assert store.load_toml(lexicon) == expected


def test_toml_with_local_dates_is_read_but_not_cached(tmp_path, cache_folder):
    path = tmp_path / "dates.toml"
    path.write_text("day = 2024-05-01\nat = 07:32:00\n")
    with open(path, "rb") as f:
        expected = tomllib.load(f)
    assert store.load_toml(path) == expected == store.load_toml(path)
    assert entries(cache_folder, "toml") == []


def test_bad_toml_raises_as_tomllib_does(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("a = ")
    with pytest.raises(tomllib.TOMLDecodeError):
        store.load_toml(path)


def test_the_folder_keeps_the_newest_entries_and_only_touches_its_own(cache_folder):
    cache_folder.mkdir()
    (cache_folder / "notes.txt").write_text("mine")
    for i in range(store.MAX_ENTRIES + 10):
        store.put("toml", store.key(str(i).encode()), b"x")
    assert len(entries(cache_folder, "toml")) == store.MAX_ENTRIES
    assert (cache_folder / "notes.txt").read_text() == "mine"
    assert store.get("toml", store.key(str(store.MAX_ENTRIES + 9).encode())) == b"x"


def test_the_folder_keeps_no_more_than_its_byte_budget(cache_folder, monkeypatch):
    monkeypatch.setattr(store, "MAX_BYTES", 10_000)
    for i in range(5):
        store.put("code", store.key(str(i).encode()), bytes(3000))
        entry = store._entry("code", store.key(str(i).encode()))
        os.utime(entry, ns=(i * 10**9, i * 10**9))  # written in this order, a second apart
    kept = entries(cache_folder, "code")
    assert sum(p.stat().st_size for p in kept) <= 10_000 and len(kept) == 3
    assert [store.get("code", store.key(str(i).encode())) is not None for i in range(5)] == [False, False] + [
        True
    ] * 3


# ---- whole processes --------------------------------------------------------------------------------

PROBE = """
import json, sys
from sar.cli import main
code = main(sys.argv[1:])
print(json.dumps(sorted(sys.modules)), file=sys.stderr)
sys.exit(code)
"""


def behave(cache_dir: Path) -> tuple[str, set[str]]:
    done = subprocess.run(
        [sys.executable, "-c", PROBE, "behave", "confirm", "--state", "level=1"],
        env={**os.environ, "SAR_CACHE_DIR": str(cache_dir)},
        capture_output=True,
        text=True,
        check=True,
    )
    import json

    return done.stdout, set(json.loads(done.stderr.splitlines()[-1]))


def test_a_second_sar_behave_answers_from_the_cache_alike(cache_folder):
    cold, cold_modules = behave(cache_folder)
    written = {p.name: p.stat().st_mtime_ns for p in cache_folder.iterdir()}
    assert {name.split("-")[0] for name in written} == {"toml", "domain", "planner", "code"}
    warm, warm_modules = behave(cache_folder)
    assert warm == cold and '"actionList"' in warm
    assert {p.name: p.stat().st_mtime_ns for p in cache_folder.iterdir()} == written  # read, not rewritten
    # the grammar, the TOML parser and the code generator's source side are not even imported
    assert "lark" in cold_modules and "tomllib" in cold_modules
    assert not {"lark", "tomllib", "services.planner.io.parser"} & warm_modules


def test_processes_starting_together_on_an_empty_cache_agree(cache_folder):
    command = [sys.executable, "-m", "sar.cli", "behave", "confirm", "--state", "level=1"]
    env = {**os.environ, "SAR_CACHE_DIR": str(cache_folder)}
    runs = [subprocess.Popen(command, env=env, stdout=subprocess.PIPE, text=True) for _ in range(4)]
    outputs = {run.communicate(timeout=120)[0] for run in runs}
    assert [run.returncode for run in runs] == [0] * 4
    assert len(outputs) == 1
    assert not [p for p in cache_folder.iterdir() if p.name.startswith(".")]  # no temporary file left
    assert behave(cache_folder)[0] in outputs
