"""Where the project's own models are: the ``hddl`` package's data files, found through the import
system so that an installed copy (not only a checkout) finds them, and the task domains they make up
(``hddl/domains.toml``: for each, its HDDL files, lexicons and census situations)."""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

from shared.cache import load_toml


def _models_dir() -> Path:
    # importlib.util, not importlib.resources: that one imports tempfile, shutil, zipfile and more in
    # every process, as much CPU as Python's own start-up (measured for `sar behave`).
    spec = importlib.util.find_spec("hddl")
    found = Path(spec.origin).parent if spec is not None and spec.origin else None
    # The models are read, composed and quoted in errors as files: a zipped install cannot serve them.
    if found is None or not found.is_dir():
        raise RuntimeError(f"the hddl models are not plain files ({found}): install sar unzipped")
    return found


HDDL_DIR = _models_dir()
SOCIAL = HDDL_DIR / "social.hddl"
MODELS = (SOCIAL, HDDL_DIR / "tangram.hddl")
LEXICON = HDDL_DIR / "lexicon.toml"
SITUATIONS = HDDL_DIR / "situations.toml"
PROBLEMS = HDDL_DIR / "problems"
DOMAINS_FILE = HDDL_DIR / "domains.toml"


@dataclass(frozen=True, slots=True)
class TaskDomain:
    """One task: the models the planner composes for it, its lexicons and its census situations."""

    name: str
    title: str
    models: tuple[Path, ...]
    lexicons: tuple[Path, ...]
    situations: Path


def task_domains(path: Path = DOMAINS_FILE) -> dict[str, TaskDomain]:
    """Every task domain of ``path``, in its order (the first is the default); a ValueError names a bad entry."""
    found: dict[str, TaskDomain] = {}
    for name, entry in load_toml(path).get("domain", {}).items():
        try:
            found[name] = TaskDomain(
                name,
                str(entry["title"]),
                tuple(path.parent / f for f in entry["models"]),
                tuple(path.parent / f for f in entry["lexicons"]),
                path.parent / entry["situations"],
            )
        except (KeyError, TypeError) as err:
            raise ValueError(f"{path}: domain {name} lacks or misspells {err}") from None
    if not found:
        raise ValueError(f"{path}: no [domain.<name>] table")
    return found


def task_domain(name: str | None = None) -> TaskDomain:
    """The task domain ``name`` (None: the default); a ValueError names the known ones."""
    domains = task_domains()
    if name is None:
        return next(iter(domains.values()))
    if name not in domains:
        raise ValueError(f"unknown task domain '{name}' (known: {', '.join(domains)})")
    return domains[name]


def domain_names() -> tuple[str, ...]:
    return tuple(task_domains())
