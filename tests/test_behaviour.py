"""The behaviour API and its commands: scripts in the paper's format, traces, seeds, errors, counts."""

from __future__ import annotations

import json

import pytest

from sar.cli import BAD_INPUT, NO_PLAN, OK, main
from services.planner import behaviour as B
from services.planner.behaviour.legacy import legacy_planner
from shared.messages import Trace, decode
from tests.conftest import LEGACY, need

SPIN = {
    "level": 4,
    "rapport": "low",
    "affect": "negative",
    "gaze": "away",
    "next-move": "small-blue-triangle spin clockwise",
}


@pytest.fixture(scope="module")
def bp() -> B.BehaviourPlanner:
    return B.default_planner()


def test_script_in_the_papers_format():
    script = B.plan_behaviour("instruct", SPIN)
    paper = script.paper()
    assert list(paper) == ["intent", "description", "actionList"]
    assert paper["intent"] == "instruct"
    assert "instruct-l4-spin-clockwise" in paper["description"]
    for action in paper["actionList"]:
        assert list(action) == ["name", "args"]
        assert all(isinstance(a, str | int) and not isinstance(a, bool) for a in action["args"])
    json.dumps(paper)
    said = [a["args"][0] for a in paper["actionList"] if a["name"] == "SayText"]
    assert said == ["Could you spin the small blue triangle clockwise, to the right?"]
    pauses = [a["args"][0] for a in paper["actionList"] if a["name"] == "Pause"]
    assert pauses and all(isinstance(p, int) for p in pauses)
    assert {"name": "PointAt", "args": ["straightOut", "both"]} in paper["actionList"]


def test_trace_explains_every_action(bp):
    script = bp.plan("instruct", SPIN)
    n = len(script.action_list)
    assert len(script.trace.steps) == n
    tasks = script.trace.tasks
    parents = [c for d in tasks for c in d.children if c < n]
    assert sorted(parents) == list(range(n)), "each action is produced by exactly one decomposition"
    assert [tasks[0].id] == list(script.trace.root) and tasks[0].task == "instruct"
    facts = {str(f) for f in bp.facts(SPIN)}
    for d in tasks:
        assert set(d.facts) <= facts
    do_turn = next(d for d in tasks if d.task == "do-instruct")
    assert do_turn.method == "instruct-l4-spin-clockwise"
    assert "(needs-to-be small-blue-triangle spin clockwise)" in do_turn.facts
    look = next(d for d in tasks if d.task == "claim-look")
    assert set(look.facts) == {"(rapport low)", "(gaze away)"}
    tree = B.explanation(script)
    assert "claim-look  <- claim-look-low-rapport-seek-user  because (rapport low) (gaze away)" in tree
    assert tree.count("SayText") == 1


def test_behave_json_prints_the_trace_the_bus_carries(bp, capsys):
    # The trace `sar behave --json` prints is the wire's Trace, decoded strictly, equal to the planner's.
    assert main(["behave", "confirm", "--state", "level=1", "--explain", "--json"]) == OK
    printed = json.loads(capsys.readouterr().out)["trace"]
    trace = decode(json.dumps(printed), Trace)
    assert trace == bp.plan("confirm", {"level": 1}).trace
    assert list(printed) == ["root", "tasks", "steps"]
    assert printed["tasks"][0]["task"] == "confirm" and printed["tasks"][0]["method"] == "confirm-turn"
    assert any("(level l1)" in t["facts"] for t in printed["tasks"])
    assert printed["steps"][0] == {"id": 0, "name": "LookInDirection", "args": ["down"]}


def test_same_seed_same_behaviour(bp):
    state = {"level": 2, "rapport": "high", "affect": "positive", "gaze": "task"}
    assert bp.plan("persist", state, seed=5) == bp.plan("persist", state, seed=5)
    assert bp.plan("persist", state) == bp.plan("persist", state)
    variety = {bp.plan("persist", state, seed=s).paper()["actionList"].__repr__() for s in range(30)}
    assert len(variety) > 1


def test_first_strategy_is_the_first_enumerated(bp):
    state = {"level": 3, "rapport": "low", "gaze": "robot", "next-move": "yellow-square keep"}
    first = bp.plan("confirm", state)
    plans = list(bp.enumerate("confirm", state))
    assert first.trace.steps == plans[0].steps


def test_unknown_intent_is_named_with_suggestions():
    with pytest.raises(B.UnknownIntent, match="unknown intent 'instrut'; did you mean instruct"):
        B.plan_behaviour("instrut", {"level": 2})


def test_state_outside_the_ontology():
    with pytest.raises(B.BadState) as err:
        B.plan_behaviour("instruct", {"level": 7, "gaze": "ceiling"})
    assert "'level' cannot be 7" in str(err.value) and "'gaze' cannot be 'ceiling'" in str(err.value)


def test_intent_needs_its_descriptor():
    with pytest.raises(B.BadState, match="'follow-script' needs 'script-step'"):
        B.plan_behaviour("follow-script", {"level": 2})


def test_no_behaviour_names_the_intent_and_unmet_conditions():
    social_only = B.BehaviourPlanner.load([B.MODELS[0]])
    with pytest.raises(B.NoBehaviour) as err:
        social_only.plan("instruct", {"level": 2})
    assert err.value.intent == "instruct"
    assert err.value.unmet == ["do-instruct: no method in the model"]


def test_unmet_preconditions_are_listed(bp):
    # Without a level no Do Turn applies: each method names the level it wanted.
    facts = tuple(f for f in bp.facts({"level": 2}) if f.predicate != "level")
    unmet = bp.unmet("persist", facts)
    assert len(unmet) == 1 and unmet[0].startswith("do-persist: persist-l1 needs (level l1)")


def test_other_languages_fall_back_to_the_default(tmp_path, bp):
    text = B.LEXICON.read_text().replace(
        "[phrase.yes-thats-it]\nlevel = 1\n", '[phrase.yes-thats-it]\nlevel = 1\nes = ["Sí, eso es."]\n'
    )
    lexicon = tmp_path / "lexicon.toml"
    lexicon.write_text(text)
    spanish = B.BehaviourPlanner(bp.domain, lexicon=B.load_lexicon(lexicon), language="es")
    said = [a.args[0] for a in spanish.plan("confirm", {"level": 1}).action_list if a.name == "SayText"]
    assert said == ["Sí, eso es."]
    said = [a.args[0] for a in spanish.plan("celebrate", {"level": 1}).action_list if a.name == "SayText"]
    assert said == ["Yay!"]


def test_the_original_model_plans_behind_the_same_api():
    legacy = legacy_planner(need(LEGACY / "misty.hddl"))
    script = legacy.plan("instruct", {"level": 4, "next-move": "small-blue-triangle spin clockwise"})
    said = [a.args[0] for a in script.action_list if a.name == "SayText"]
    assert said[:3] == ["Could you spin the", "small blue triangle", "right"]
    assert "spin-right" in script.description
    assert legacy.plan("confirm", {"level": 1}).action_list


def test_census_counts_and_reports_first(bp):
    c = B.census(bp, rendered=True)
    assert c.unique >= 1500
    assert 0 < c.first < c.unique
    assert c.rendered is not None and c.rendered > c.unique
    assert sum(i.no_behaviour for i in c.intents) == 0
    assert {i.intent for i in c.intents} == set(bp.intents)
    assert c.seconds < 30  # the benchmark holds the real bound (2 s); this only catches a blow-up


# ---- commands ------------------------------------------------------------------------------------------


def test_behave_prints_the_script(capsys):
    assert (
        main(["behave", "instruct", "--state", "level=4", "rapport=low", "next-move=yellow-square flip"])
        == OK
    )
    out = json.loads(capsys.readouterr().out)
    assert out["intent"] == "instruct" and "instruct-l4-flip" in out["description"]
    assert any(a["args"] == ["Can you try flipping the yellow square over?"] for a in out["actionList"])


def test_behave_explain(capsys):
    assert main(["behave", "confirm", "--state", "level=1", "--explain"]) == OK
    out = capsys.readouterr().out
    assert "do-confirm  <- confirm-l1" in out and "because (level l1)" in out
    assert main(["behave", "confirm", "--state", "level=1", "--explain", "--json", "--seed", "2"]) == OK
    assert "trace" in json.loads(capsys.readouterr().out)


@pytest.mark.parametrize(
    ("argv", "code", "message"),
    [
        (["behave", "instrct", "--state", "level=2"], BAD_INPUT, "did you mean instruct"),
        (["behave", "instruct", "--state", "level=8"], BAD_INPUT, "'level' cannot be 8"),
        (["behave", "instruct", "--state", "level"], BAD_INPUT, "not of the form key=value"),
        (["behave", "follow-script", "--state", "level=2"], BAD_INPUT, "needs 'script-step'"),
        (
            ["behave", "instruct", "--model", "hddl/social.hddl", "--state", "level=2"],
            NO_PLAN,
            "no behaviour for 'instruct'",
        ),
        (["behave", "instruct", "--model", "nowhere.hddl", "--state", "level=2"], BAD_INPUT, "nowhere.hddl"),
    ],
)
def test_behave_bad_input_is_a_message_not_a_trace(capsys, argv, code, message):
    assert main(argv) == code
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_behaviours_count(capsys):
    assert main(["behaviours", "count", "--json"]) == OK
    data = json.loads(capsys.readouterr().out)
    assert data["methods"] >= 121 and data["tasks"] >= 32
    assert data["unique"] >= 1500 and data["first"] > 0
    assert main(["behaviours", "count", "--intent", "greet"]) == OK
    assert "unique behaviours (distinct symbolic action scripts)" in capsys.readouterr().out


def test_behaviours_list(capsys):
    assert main(["behaviours", "list", "--intent", "greet", "--limit", "3"]) == OK
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3 and all(line.startswith("greet level=") for line in lines)
    assert main(["behaviours", "list", "--intent", "thank", "--limit", "2", "--json"]) == OK
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(rows) == 2 and rows[0]["intent"] == "thank" and rows[0]["actionList"]
    assert main(["behaviours", "list", "--intent", "nonsense"]) == BAD_INPUT


# ---- the memo --------------------------------------------------------------------------------------
def _states(bp: B.BehaviourPlanner, count: int) -> list[tuple[str, dict]]:
    """``count`` distinct (intent, state) pairs of the census space that plan, taken from every intent in
    turn (every 7th state of each)."""
    from itertools import chain, islice, zip_longest

    from services.planner.behaviour.enumeration import state_space

    spaces = [islice(state_space(bp, B.load_situations(), [i]), 0, None, 7) for i in bp.intents]
    picked = []
    for pair in chain.from_iterable(zip_longest(*spaces)):
        if pair is None:
            continue
        try:
            bp.plan(*pair)
        except B.BehaviourError:
            continue
        picked.append(pair)
        if len(picked) == count:
            break
    return picked


def test_a_remembered_behaviour_is_the_one_planning_gives():
    remembering = B.BehaviourPlanner.load()
    fresh = B.BehaviourPlanner.load()
    pairs = _states(remembering, 120)
    assert len(pairs) >= 100 and len({intent for intent, _ in pairs}) >= 8
    for intent, state in pairs:
        first = remembering.plan(intent, state)
        again = remembering.plan(intent, state)
        assert again is first  # from the memo
        planner = fresh.planner  # the search itself, no memo in between
        facts = fresh.facts(state, intent)
        assert again == fresh.plan(intent, state)
        assert again.trace.steps == planner.solve(facts, fresh._intent_tasks(intent)).plan.steps


def test_the_memo_is_bounded_and_forgets_the_least_recently_used():
    bp = B.BehaviourPlanner.load()
    size = B.planner.MEMO_SIZE
    pairs = _states(bp, size + 40)
    assert len(pairs) == size + 40 and bp.remembered == size  # the last `size` of them
    held = [bp.plan(*pair) for pair in pairs[-size:]]  # each from the memo, in the order it has them
    again = [bp.plan(*pair) for pair in pairs[-size:]]
    assert all(a is b for a, b in zip(again, held, strict=True))
    bp.plan(*pairs[-size])  # the least recently used, used again
    bp.plan(*pairs[0])  # a forgotten one, planned again: the least recently used now goes
    assert bp.remembered == size
    assert bp.plan(*pairs[-size]) is held[0]  # kept: it was used
    replanned = bp.plan(*pairs[-size + 1])
    assert replanned == held[1] and replanned is not held[1]  # forgotten, so planned again (the same)


def test_seeded_plans_and_failures_are_not_remembered():
    bp = B.BehaviourPlanner.load()
    state = {"level": 2, "rapport": "high", "affect": "positive", "gaze": "task"}
    for seed in range(10):
        bp.plan("persist", state, seed=seed)
    social_only = B.BehaviourPlanner.load([B.MODELS[0]])
    with pytest.raises(B.NoBehaviour):
        social_only.plan("instruct", {"level": 2})
    assert bp.remembered == 0 and social_only.remembered == 0
    assert bp.plan("persist", state) is bp.plan("persist", state) and bp.remembered == 1
