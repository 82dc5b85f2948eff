"""The HDDL models in hddl/: standard HDDL, consistent with the ontology and the lexicon, and complete.

Every task domain of hddl/domains.toml (tangram, tea) is held to the same checks, each composed with the
one social library; what only one task has (a piece and its move, a step of the routine) is tested for it.
Every count here is measured on the models, over the same state space as `sar behaviours`.
"""

from __future__ import annotations

import re
from collections import Counter
from itertools import product
from pathlib import Path

import pytest

from sar.cli import OK, main
from services.planner import behaviour as B
from services.planner.behaviour.enumeration import CORE, Enumerator, reachable_predicates, state_space
from services.planner.behaviour.models import PROBLEMS as PROBLEM_DIR
from services.planner.behaviour.models import task_domains
from services.planner.io.parser import load_domain, load_problem
from services.planner.model import And, Atom, Subtask
from services.planner.validate import validate

SOCIAL, TANGRAM = (str(p) for p in B.MODELS)
DOMAINS = task_domains()
TEA = str(DOMAINS["tea"].models[-1])
TASK_FILES = {name: str(d.models[-1]) for name, d in DOMAINS.items()}  # each domain's own file
PROBLEMS = sorted(PROBLEM_DIR.glob("*.hddl"))
STANDARD_REQUIREMENTS = {
    ":hierarchy",
    ":typing",
    ":method-preconditions",
    ":negative-preconditions",
    ":equality",
}


@pytest.fixture(scope="module", params=list(DOMAINS))
def domain(request) -> str:
    return request.param


@pytest.fixture(scope="module")
def bp(domain) -> B.BehaviourPlanner:
    return B.default_planner() if domain == "tangram" else B.BehaviourPlanner.for_domain(domain)


@pytest.fixture(scope="module")
def situations(domain) -> list[dict]:
    return B.load_situations(DOMAINS[domain].situations)


@pytest.fixture(scope="module")
def tangram() -> B.BehaviourPlanner:
    return B.default_planner()


@pytest.fixture(scope="module")
def tea() -> B.BehaviourPlanner:
    return B.BehaviourPlanner.for_domain("tea")


@pytest.fixture(scope="module")
def elsewhere(domain) -> set[str]:
    """Every name (constant, phrase) the other task domains' models declare."""
    others = [B.BehaviourPlanner.for_domain(d).domain for d in DOMAINS if d != domain]
    return {c.name for d in others for c in d.constants}


@pytest.fixture(scope="module")
def enumerated(bp, situations) -> tuple[Enumerator, list[tuple[str, dict, list]]]:
    """Every state of the census space with its plans (symbolic scripts)."""
    enum = Enumerator(bp)
    rows = [(intent, state, enum.plans(intent, state)) for intent, state in state_space(bp, situations)]
    return enum, rows


def atoms_of(formula) -> list[Atom]:
    if isinstance(formula, Atom):
        return [formula]
    if isinstance(formula, And):
        return [a for f in formula.args for a in atoms_of(f)]
    pytest.fail(f"preconditions are conjunctions of atoms, not {type(formula).__name__}")


# ---- standard HDDL ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "files",
    [[SOCIAL], [TANGRAM], [SOCIAL, TANGRAM], [TEA], [SOCIAL, TEA]],
    ids=["social", "tangram", "composed", "tea", "tea-composed"],
)
def test_models_validate(files):
    assert validate(load_domain(*files)) == []


def test_sar_check_passes_on_models_and_problems(capsys):
    tangram_problems = [str(p) for p in PROBLEMS if load_problem(p).domain == "sar-tangram"]
    assert main(["check", SOCIAL, TANGRAM, *tangram_problems]) == OK
    social_problems = [str(p) for p in PROBLEMS if load_problem(p).domain == "sar-social"]
    assert main(["check", SOCIAL, *social_problems]) == OK
    tea_problems = [str(p) for p in PROBLEMS if load_problem(p).domain == "sar-tea"]
    assert tea_problems and main(["check", SOCIAL, TEA, *tea_problems]) == OK
    assert "ok:" in capsys.readouterr().out


@pytest.mark.parametrize("path", [SOCIAL, TANGRAM, TEA], ids=["social", "tangram", "tea"])
def test_no_dialect(path):
    text = re.sub(r";[^\n]*", "", Path(path).read_text())
    assert '"' not in text, "quoted strings: speech belongs in the lexicon"
    assert not re.search(r"(?<![\w-])\d+(?![\w-])", text), "bare numbers: use typed constants such as ms300"
    assert "::" not in text and ":precondition:" not in text
    domain = load_domain(path)
    assert set(domain.requirements) <= STANDARD_REQUIREMENTS


def test_no_name_is_used_for_two_kinds_of_thing(domain):
    # Standard parsers (e.g. unified-planning) keep one namespace and fold case.
    d = load_domain(SOCIAL, TASK_FILES[domain])
    kinds: dict[str, set[str]] = {}
    for kind, names in (
        ("type", [t.name for t in d.types]),
        ("predicate", [p.name for p in d.predicates]),
        ("constant", [c.name for c in d.constants]),
        ("task", [t.name for t in d.tasks]),
        ("method", [m.name for m in d.methods]),
        ("action", [a.name for a in d.actions]),
    ):
        for n in names:
            kinds.setdefault(n.lower(), set()).add(kind)
    assert {n: k for n, k in kinds.items() if len(k) > 1} == {}
    assert len({m.name for m in d.methods}) == len(d.methods)


@pytest.mark.slow
def test_a_standard_parser_reads_each_file():
    import unified_planning.io as up

    for domain, problem in (
        (SOCIAL, PROBLEM_DIR / "persist-social-only.hddl"),
        (TANGRAM, PROBLEM_DIR / "instruct-spin.hddl"),
        (TEA, PROBLEM_DIR / "tea-too-soon.hddl"),
    ):
        parsed = up.PDDLReader().parse_problem(domain, str(problem))
        assert len(parsed.methods) == len(load_domain(domain).methods)


# ---- size --------------------------------------------------------------------------------------------


def test_at_least_121_methods_on_32_tasks(tangram):
    assert len(tangram.domain.methods) >= 121
    assert len({m.task for m in tangram.domain.methods}) >= 32


def test_at_least_1500_unique_behaviours(domain, enumerated):
    _, rows = enumerated
    unique = {script for _, _, plans in rows for script in plans}
    firsts = {plans[0] for _, _, plans in rows if plans}
    assert len(unique) >= 1500
    assert 0 < len(firsts) < len(unique)


def test_split_enumeration_equals_the_planners_own(bp, situations):
    # The census plans each subtask apart (no action has effects); check it against whole-plan enumeration.
    fast, slow = Enumerator(bp), Enumerator(bp, split=False)
    space = list(state_space(bp, situations))
    for intent, state in space[:: max(1, len(space) // 150)]:
        assert fast.plans(intent, state) == slow.plans(intent, state), (intent, state)


# ---- consistency with the ontology -----------------------------------------------------------------------


def test_primitive_actions_are_ontology_robot_actions(bp):
    o = bp.ontology
    for action in bp.domain.actions:
        spec = o.action_by_name.get(action.name)
        assert spec is not None, f"{action.name} is not a robot action of the ontology"
        assert [p.type for p in action.params] == [p.type for p in spec.params], action.name
        assert action.precondition == And() or not atoms_of(action.precondition), (
            "actions are robot-independent"
        )


def test_every_vocabulary_is_a_type_of_some_domain():
    types = {t.name for d in DOMAINS for t in B.BehaviourPlanner.for_domain(d).domain.types}
    assert {v.name for v in B.default_planner().ontology.vocabularies} <= types


def test_types_and_constants_match_the_vocabularies(bp, elsewhere):
    o = bp.ontology
    parents = {t.name: t.parents for t in bp.domain.types}
    for v in o.vocabularies:
        if v.name not in parents:
            continue  # another task's vocabulary (the test above holds each to some domain)
        assert parents[v.name] == ((v.parent,) if v.parent else ("object",)), v.name
    for c in bp.domain.constants:
        if c.type == "phrase":
            continue
        if c.type == "duration":
            assert o.duration_ms(c.name) is not None, c.name
            continue
        assert o.symbol_type(c.name) == c.type, f"constant {c.name} - {c.type} is not in that vocabulary"
    declared = {c.name for c in bp.domain.constants}
    for v in o.vocabularies:
        if v.name in parents:  # a value of a shared vocabulary may belong to another task (tea's `waiting`)
            missing = {val.symbol for val in v.values} - declared - elsewhere
            assert not missing, f"{v.name} values missing from every model: {sorted(missing)}"


def test_predicates_are_descriptors_with_allowed_values(bp):
    o = bp.ontology
    by_pred = o.descriptor_by_predicate
    for p in bp.domain.predicates:
        d = by_pred.get(p.name)
        assert d is not None, f"predicate {p.name} is no state descriptor"
        types = [d.type] if d.kind == "value" else [q.type for q in d.params]
        assert [q.type for q in p.params] == types, p.name
    for m in bp.domain.methods:
        params = {q.name: q.type for q in m.params}
        for atom in atoms_of(m.precondition):
            d = by_pred[atom.predicate]
            types = [d.type] if d.kind == "value" else [q.type for q in d.params]
            for arg, t in zip(atom.args, types, strict=True):
                if arg.startswith("?"):
                    assert o.is_a(params[arg], t), f"{m.name}: {arg} - {params[arg]} is no {t}"
                else:
                    assert arg in o.symbols(t), f"{m.name}: {arg} is not an allowed {t} of {d.name}"


def test_no_precondition_on_the_robot(bp):
    predicates = {a.predicate for m in bp.domain.methods for a in atoms_of(m.precondition)}
    assert predicates <= {d.predicate for d in bp.ontology.descriptors}
    assert not {"robot", "platform", "robot-type"} & predicates


# ---- consistency with the lexicon --------------------------------------------------------------------


def _speech(domain):
    """Every (phrase, slot a, slot b) a method says, directly or through say-and-pause."""
    for m in domain.methods:
        for s in m.network.subtasks:
            if s.name in ("SayText", "say-and-pause") and not s.args[0].startswith("?"):
                yield m, s.args


def test_every_phrase_used_is_in_the_lexicon(bp, elsewhere):
    phrases = {c.name for c in bp.domain.constants if c.type == "phrase"}
    assert phrases <= set(bp.lexicon.phrases), sorted(phrases - set(bp.lexicon.phrases))
    used = {args[0] for _, args in _speech(bp.domain)}
    assert used == phrases, "declared phrases nobody says, or said but undeclared"
    # the shared lexicon also words the other tasks' phrases; nothing in it is said by no domain
    unsaid = set(bp.lexicon.phrases) - phrases - elsewhere
    assert not unsaid, sorted(unsaid)


def test_slots_match_the_wordings(bp):
    for m, (phrase, a, b) in _speech(bp.domain):
        for text in bp.lexicon.phrases[phrase].wordings["en"]:
            assert ("{a}" in text) == (a != "nothing"), f"{m.name}: {phrase} slot a"
            assert ("{b}" in text) == (b != "nothing"), f"{m.name}: {phrase} slot b"


def test_every_term_has_a_name(bp):
    o = bp.ontology
    terms = {c.name for c in bp.domain.constants if o.is_a(c.type, "term")}
    assert terms <= set(bp.lexicon.terms), sorted(terms - set(bp.lexicon.terms))


def test_every_term_of_the_ontology_has_a_name_in_some_domain():
    named = {t for d in DOMAINS for t in B.BehaviourPlanner.for_domain(d).lexicon.terms}
    assert set(B.default_planner().ontology.symbols("term")) <= named


def test_every_phrase_has_a_level_and_two_wordings(bp):
    for name, phrase in bp.lexicon.phrases.items():
        assert 0 <= phrase.level <= 4, name
        assert len(phrase.wordings["en"]) >= 2, f"{name}: give several wordings for variety"


# ---- coverage and behaviour ----------------------------------------------------------------------------


def test_no_method_is_unreachable(bp, enumerated):
    enum, _ = enumerated
    unused = {m.name for m in bp.domain.methods} - enum.methods_used()
    assert unused == set()


def test_every_intent_has_a_behaviour_at_every_level(bp):  # in each domain
    o = bp.ontology
    values = {n: [v.value for v in o.vocabulary_by_name[o.descriptor_by_name[n].type].values] for n in CORE}
    for intent in o.intents:
        needs = {
            n: [v.value for v in o.vocabulary_by_name[o.descriptor_by_name[n].type].values]
            for n in intent.needs
        }
        for combo in product(*values.values(), *needs.values()):
            state = dict(zip([*values, *needs], combo, strict=True))
            script = bp.plan(intent.name, state)
            assert script.action_list, (intent.name, state)


def explicitness(bp, script) -> int:
    """The highest level among the phrases a behaviour says (1 when it says only neutral ones)."""
    levels = [bp.lexicon.phrases[args[0]].level for name, args in script if name == "SayText"]
    return max([1, *levels])


def test_higher_levels_are_more_explicit(bp, enumerated):
    _, rows = enumerated
    by_level: dict[int, Counter] = {}
    for intent, state, plans in rows:
        for script in plans:
            assert explicitness(bp, script) == state["level"], (intent, state, script)
        by_level.setdefault(state["level"], Counter())[intent] += len(plans)
    assert sorted(by_level) == [1, 2, 3, 4]


def test_level_4_instruct_names_the_piece_and_the_move(tangram):
    bp = tangram
    script = bp.plan("instruct", {"level": 4, "next-move": "small-blue-triangle spin clockwise"})
    said = " ".join(a.args[0] for a in script.action_list if a.name == "SayText")
    assert "small blue triangle" in said and "clockwise" in said
    level_2 = bp.plan("instruct", {"level": 2, "next-move": "small-blue-triangle spin clockwise"})
    said_2 = " ".join(a.args[0] for a in level_2.action_list if a.name == "SayText")
    assert "triangle" not in said_2


def _take_turn_plans(bp, state):
    return [
        tuple((s.name, s.args) for s in p.steps)
        for p in bp.planner.enumerate(bp.facts(state), (Subtask("t", "take-turn"),))
    ]


def test_low_rapport_take_turn_shifts_gaze_to_the_user(bp):
    for gaze, affect in product(("task", "robot", "away"), ("positive", "negative")):
        low = _take_turn_plans(bp, {"level": 2, "rapport": "low", "gaze": gaze, "affect": affect})
        high = _take_turn_plans(bp, {"level": 2, "rapport": "high", "gaze": gaze, "affect": affect})
        assert low and high
        for plan in low:
            assert ("LookInDirection", ("center",)) in plan, (gaze, plan)
        assert set(low).isdisjoint(high), "low rapport must change how the turn is taken"


def test_take_and_release_turn_read_only_social_state(bp):
    for task in ("take-turn", "release-turn"):
        assert reachable_predicates(bp.domain, task) <= {"rapport", "affect", "gaze"}


def test_tea_instructs_the_due_step_by_name_from_level_3(tea):
    state = {"task-state": "error", "tea-step": "boil-kettle"}
    said = {
        level: " ".join(
            a.args[0]
            for a in tea.plan("instruct", {**state, "level": level}).action_list
            if a.name == "SayText"
        )
        for level in (2, 3, 4)
    }
    assert "kettle" not in said[2]
    assert "boil the kettle" in said[3] and "boil the kettle" in said[4]
    too_soon = tea.plan("instruct", {**state, "level": 4, "step-fault": "too-soon"})
    assert too_soon.description == "instruct by tea-instruct-l4-too-soon"


def test_tea_says_where_a_missing_item_is_at_level_4(tea):
    behaviour = tea.plan("reconcile-belief", {"level": 4, "needed-item": "milk fridge"})
    said = " ".join(a.args[0] for a in behaviour.action_list if a.name == "SayText")
    assert "milk" in said and "fridge" in said


def test_a_state_of_another_task_plans_with_the_general_methods(tangram, tea):
    # Perception for one task can report values only another task's model declares: no error, no match.
    assert tangram.plan("inform", {"level": 2, "task-state": "waiting"}).description == "inform by inform-l2"
    assert tea.plan("inform", {"level": 4, "task-state": "on-paper"}).description == "inform by tea-inform-l4"
