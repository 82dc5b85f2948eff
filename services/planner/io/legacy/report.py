"""Repairs: what the importer changed or inferred, where, and the report that counts and lists them."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import msgspec

from services.planner.model import NOWHERE, Pos


class Repair(msgspec.Struct, frozen=True):
    """One thing the importer changed or inferred, where, and why."""

    kind: str
    message: str
    pos: Pos = NOWHERE

    def __str__(self) -> str:
        if self.pos == NOWHERE:
            return self.message
        where = f"{self.pos.file}:{self.pos.line}" if self.pos.line else self.pos.file
        return f"{where}: {self.message}"


class RepairLog(list[Repair]):
    """The repairs of one read, import or problem, in the order they were made.

    Every stage appends to the one log it is given, so the report lists repairs in the order the
    stages ran, whichever module did the work.
    """

    def note(self, kind: str, message: str, pos: Pos = NOWHERE) -> None:
        self.append(Repair(kind, message, pos))


KINDS: dict[str, str] = {
    "heading": "free-text headings between methods dropped",
    "keyword-typo": "keyword typos fixed (::ordered-subtasks, :precondition:)",
    "empty-precondition": "empty :precondition() read as empty (the original read the subtasks as preconditions)",
    "missing-and": "condition or subtask lists without 'and' read as conjunctions",
    "unquoted-text": "unquoted speech read as one phrase",
    "negative-condition": "negative conditions dropped (the original tested positive atoms only)",
    "case-variant": "names in mixed case unified",
    "invalid-name": "names that are not valid HDDL renamed",
    "duplicate-method": "duplicate method names renamed",
    "parameters-filled": "method :parameters filled with the variables actually used",
    "extra-arguments": "extra task arguments dropped (the original ignored them)",
    "missing-arguments": "calls with too few arguments (left for the validator to reject)",
    "short-head": "method heads narrower than their task padded with variables they ignore",
    "method-of-action": "methods of a name that is an action dropped (the original ran the action)",
    "unbound-variable": "variables bound by neither the task nor the precondition",
    "predicate-inferred": "predicates declared from their use, with their arity",
    "arity-mismatch": "predicates used with different arities",
    "task-declared": "tasks declared from their method heads",
    "undefined-task": "tasks called but defined by no method",
    "action-typed": "primitive actions declared with typed parameters",
    "phrase": "quoted strings turned into phrase constants (see the lexicon)",
    "duration": "integers where a duration is expected turned into duration constants",
    "number": "other integers turned into number constants",
    "type-conflict": "variables used with incompatible types",
    "type-mismatch": "constants used where another type is expected",
    "fact-ignored": "state facts the model never tests dropped",
    "unknown-form": "top-level forms that are not methods or actions dropped",
    "unknown-keyword": "unknown keywords dropped",
    "stray-item": "unreadable items dropped",
    "stray-paren": "unmatched parentheses dropped",
    "unordered-subtasks": ":subtasks read in the order written",
    "action-body": "action preconditions or effects dropped",
}


def counts(repairs: Iterable[Repair]) -> dict[str, int]:
    """How many repairs of each kind, in order of first appearance."""
    out: dict[str, int] = {}
    for r in repairs:
        out[r.kind] = out.get(r.kind, 0) + 1
    return out


def format_report(repairs: Sequence[Repair], *, details: bool = True) -> str:
    """The repair report: a count per kind, then (with ``details``) every repair with its file:line."""
    tally = counts(repairs)
    width = max((len(k) for k in tally), default=0)
    lines = [f"{len(repairs)} repairs of {len(tally)} kinds:"]
    lines += [f"  {kind:<{width}} {n:>4}  {KINDS.get(kind, '')}" for kind, n in tally.items()]
    if details:
        for kind in tally:
            lines.append(f"\n{kind}:")
            lines += [f"  {r}" for r in repairs if r.kind == kind]
    return "\n".join(lines) + "\n"
