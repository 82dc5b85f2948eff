"""Import the original sarBehaviorGen models (a loose HDDL dialect) as a standard Domain plus a phrase lexicon.

The original system (Wilson & Yang, HRI 2024) read its models with a forgiving Pyhop-style reader: no
declarations, free-text headings between methods, quoted strings and integers as arguments, keyword typos,
names in mixed case. This package has its own small tokenizer for that dialect (the lark grammar stays
standard) and works in two stages:

1. :func:`read_legacy` reads a file into :class:`LegacyMethod` / :class:`LegacyAction` records as the
   original meant them, repairing only syntax (headings, keyword typos, a missing ``and``, unquoted speech).
   An empty ``:precondition()`` is read as empty: the original read the subtasks below it as preconditions,
   which is why, as published, it found no plan for its own scenarios.
2. :func:`import_legacy` turns those records into a typed standard :class:`Domain`: names unified, methods
   given unique names and their parameters, tasks and predicates declared from use, types inferred, quoted
   strings and integers replaced by constants whose wording the :class:`Lexicon` keeps.

:func:`legacy_problem` turns a state and a request written the original's way into a standard problem.
Every repair is a :class:`Repair` naming file:line and what was done.

Modules, in the order the data flows: ``tokens`` and ``reader`` (the dialect into ``records``); the
import stages ``spelling``, ``arity``, ``inference`` and ``constants``, run by ``importer`` over the
``vocabulary``; ``scenario`` (requests as problems); ``lexicon``, ``names`` and ``report`` beside them.
"""

from services.planner.io.legacy.importer import Imported, import_legacy, import_model
from services.planner.io.legacy.lexicon import Lexicon, lexicon_toml, read_lexicon
from services.planner.io.legacy.names import slug
from services.planner.io.legacy.reader import read_legacy, read_legacy_files
from services.planner.io.legacy.records import Call, LegacyAction, LegacyMethod, LegacyModel, Term, Words
from services.planner.io.legacy.report import KINDS, Repair, counts, format_report
from services.planner.io.legacy.scenario import Scenario, legacy_problem, undefined_task_message
from services.planner.io.legacy.vocabulary import LATTICE, PRIMITIVES, REQUIREMENTS, TYPES, VOCABULARY

__all__ = [
    "KINDS",
    "LATTICE",
    "PRIMITIVES",
    "REQUIREMENTS",
    "TYPES",
    "VOCABULARY",
    "Call",
    "Imported",
    "LegacyAction",
    "LegacyMethod",
    "LegacyModel",
    "Lexicon",
    "Repair",
    "Scenario",
    "Term",
    "Words",
    "counts",
    "format_report",
    "import_legacy",
    "import_model",
    "legacy_problem",
    "lexicon_toml",
    "read_legacy",
    "read_legacy_files",
    "read_lexicon",
    "slug",
    "undefined_task_message",
]
