"""Problems from the original's requests: its state facts and task, as a standard problem over an import."""

from __future__ import annotations

import difflib

import msgspec

from services.planner.errors import Diagnostic, HddlError
from services.planner.io.legacy.importer import Imported
from services.planner.io.legacy.lexicon import Lexicon, number_kind, number_name
from services.planner.io.legacy.names import fresh, slug, valid_name
from services.planner.io.legacy.reader import read_calls
from services.planner.io.legacy.records import Call, Term, Words, extra_arguments, show
from services.planner.io.legacy.report import Repair, RepairLog
from services.planner.model import TRUE, And, Atom, Domain, Param, Pos, Problem, Subtask, TaskNetwork


class Scenario(msgspec.Struct, frozen=True):
    """A request in the original's form as a standard problem, with the lexicon of its new phrases."""

    problem: Problem
    lexicon: Lexicon
    repairs: tuple[Repair, ...] = ()


def legacy_problem(imported: Imported, facts: str, task: str, name: str = "scenario") -> Scenario:
    """A standard problem from the original's state facts and request.

    ``facts`` is written the original's way, e.g. ``(needsToBe "small blue triangle" spin right) (level l4)``;
    ``task`` is ``instruct misty`` or ``(instruct misty)``. Facts the model never tests are dropped and extra
    task arguments ignored, as the original did, each noted as a repair; quoted words new to the model
    become phrase objects whose wording the scenario's lexicon keeps. A task the model does not define is
    an HddlError saying so.
    """
    return _ProblemBuilder(imported).build(facts, task, name)


class _ProblemBuilder:
    """Turns the original's state facts and request into a problem over an imported domain."""

    def __init__(self, imported: Imported) -> None:
        self.imported = imported
        domain = imported.domain
        # Looked up case-folded: the original matched names whatever their case.
        self.preds = {p.name.lower(): p for p in domain.predicates}
        self.tasks = {t.name.lower(): t for t in domain.tasks}
        self.actions = {a.name.lower(): a for a in domain.actions}
        self.defined = {m.task.lower() for m in domain.methods} | set(self.actions)
        self.constants = {c.name.lower(): c.name for c in domain.constants}
        self.phrase_of = {text: name for name, text in imported.lexicon.phrases.items()}
        self.objects: dict[str, str] = {}
        self.phrases: dict[str, str] = {}
        self.numbers: dict[str, int] = {}
        self.repairs = RepairLog()

    def build(self, facts: str, request: str, name: str) -> Scenario:
        task = self._request(request)
        init = tuple(dict.fromkeys(a for a in map(self._fact, read_calls(facts, "<facts>")) if a is not None))
        problem = Problem(
            name=name,
            domain=self.imported.domain.name,
            objects=tuple(Param(o, t) for o, t in self.objects.items()),
            htn=TaskNetwork((task,), (), TRUE, True),
            init=init,
        )
        return Scenario(problem, Lexicon(self.phrases, self.numbers), tuple(self.repairs))

    def _request(self, text: str) -> Subtask:
        bare = not text.lstrip().startswith("(")  # `instruct misty`, read as `(instruct misty)`
        calls = read_calls(f"({text})" if bare else text, "<request>", "a task such as (instruct misty)")
        if len(calls) != 1:
            raise HddlError(Diagnostic(f"expected one task to plan, found {len(calls)}", Pos("<request>")))
        call = calls[0]
        if bare and call.pos.line == 1:  # the place in the text as given, without the added '('
            call = msgspec.structs.replace(
                call, pos=msgspec.structs.replace(call.pos, column=call.pos.column - 1)
            )
        if call.name.lower() not in self.defined:
            raise HddlError(Diagnostic(undefined_task_message(call.name, self.imported.domain), call.pos))
        signature = self.tasks.get(call.name.lower()) or self.actions[call.name.lower()]
        params = signature.params
        if len(call.args) < len(params):
            raise HddlError(
                Diagnostic(
                    f"task {signature.name} takes {len(params)} argument(s), {len(call.args)} given", call.pos
                )
            )
        if len(call.args) > len(params):
            self.repairs.append(extra_arguments(signature.name, len(params), call))
        args = tuple(self._arg(a, p.type, call, "task") for a, p in zip(call.args, params, strict=False))
        return Subtask("_t0", signature.name, args, call.pos)

    def _fact(self, call: Call) -> Atom | None:
        pred = self.preds.get(call.name.lower())
        shown = _shown(call)
        if pred is None:
            self.repairs.note(
                "fact-ignored", f"the model never tests '{call.name}'; fact {shown} dropped", call.pos
            )
            return None
        if len(pred.params) != len(call.args):
            self.repairs.note(
                "fact-ignored",
                f"{pred.name} takes {len(pred.params)} argument(s); fact {shown} dropped",
                call.pos,
            )
            return None
        return Atom(pred.name, tuple(self._arg(a, "object", call, "fact") for a in call.args), call.pos)

    def _arg(self, arg: Term, slot: str, call: Call, what: str) -> str:
        """A fact's or the task's argument as a constant; ``call``, the ``what`` it is in, for messages."""
        if isinstance(arg, Words):
            return self._phrase(arg.text)
        if isinstance(arg, int):
            kind = number_kind(slot)
            return self._known(number_name(arg, kind), kind, number=arg)
        if arg.startswith("?"):
            raise HddlError(
                Diagnostic(
                    f"variable {arg} in the {what} {_shown(call)}: a state or request names constants, "
                    "not variables",
                    call.pos,
                )
            )
        return self._known(valid_name(arg), slot)

    def _known(self, name: str, type_: str, number: int | None = None) -> str:
        """The model's constant of that name, else a problem object of that type (declared once)."""
        found = self.constants.get(name.lower())
        if found is not None:
            return found
        if name not in self.objects:
            self.objects[name] = type_
            if number is not None:
                self.numbers[name] = number
        return name

    def _phrase(self, text: str) -> str:
        found = self.phrase_of.get(text)
        if found is None:
            found = self.phrase_of[text] = fresh(slug(text), set(self.constants) | set(self.objects))
            self.objects[found] = "phrase"
            self.phrases[found] = text
        return found


def _shown(call: Call) -> str:
    return "(" + " ".join([call.name, *(show(a) for a in call.args)]) + ")"


def undefined_task_message(name: str, domain: Domain) -> str:
    """``task correct is not defined by the model``, with what the model has that comes close."""
    message = f"task {name} is not defined by the model"
    defined = sorted({m.task for m in domain.methods})
    close = difflib.get_close_matches(name.lower(), [t.lower() for t in defined], n=2, cutoff=0.75)
    hints = [f"did you mean {next(t for t in defined if t.lower() == c)}?" for c in close]
    for m in domain.methods:
        if m.name.lower().replace("-", "") == name.lower().replace("-", ""):
            hints.append(f"{m.name} is a method of {m.task}")
            break
    used = _condition_using(name, domain)
    if used:
        hints.append(f"{used[0]} is a condition of method {used[1]} (task {used[2]})")
    return message + (f" ({'; '.join(hints)})" if hints else f"; it defines {', '.join(defined)}")


def _condition_using(symbol: str, domain: Domain) -> tuple[str, str, str] | None:
    for m in domain.methods:
        for atom in m.precondition.args if isinstance(m.precondition, And) else ():
            if isinstance(atom, Atom) and symbol.lower() in (a.lower() for a in atom.args):
                return str(atom), m.name, m.task
    return None
