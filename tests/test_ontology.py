"""The ontology: its taxonomy, descriptors, robot actions, state-to-facts conversion and exports."""

from __future__ import annotations

import json

import msgspec
import pytest
from rdflib import OWL, RDF, RDFS, Graph, URIRef

from shared import ontology as onto
from shared.ontology import StateError


@pytest.fixture(scope="module")
def o() -> onto.Ontology:
    return onto.load()


def test_eight_major_intents_split_task_and_social(o):
    top = o.top_intents()
    assert len(top) == 8
    names = {i.name for i in top}
    assert {"inform", "instruct", "confirm", "inquire", "follow-script", "persist"} <= names
    assert {i.category for i in top} == {"task", "social"}
    assert sum(i.category == "task" for i in top) == 4


def test_every_intent_has_a_definition_and_a_speech_act(o):
    acts = {a.name for a in o.speech_acts}
    assert acts == {"assertive", "directive", "commissive", "expressive", "declaration"}
    for i in o.intents:
        assert i.definition and i.label
        assert i.speech_act in acts


def test_sub_intents_sit_under_major_ones(o):
    assert o.intent_by_name["reconcile-belief"].parent == "inform"
    for i in o.intents:
        if i.parent:
            assert o.intent_by_name[i.parent].parent is None, f"{i.name} is nested more than one level"
    assert {c.name for c in o.children("socialize")} >= {"greet", "thank", "farewell"}


def test_turn_phases(o):
    turns = {t.name: t for t in o.turns}
    assert list(turns) == ["take-turn", "do-turn", "release-turn"]
    assert turns["take-turn"].reusable and turns["release-turn"].reusable
    assert not turns["do-turn"].reusable


def test_descriptors_the_paper_names(o):
    for name in ("level", "rapport", "affect", "gaze", "task-state", "next-move", "utterance"):
        d = o.descriptor_by_name[name]
        assert d.predicate and d.description
    levels = o.vocabulary_by_name["help-level"].values
    assert [v.value for v in levels] == [1, 2, 3, 4]
    assert all(v.meaning and v.politeness and v.example for v in levels)
    assert levels[0].example == "Yes, that's it."


def test_every_value_descriptor_has_values_with_symbols(o):
    for d in o.descriptors:
        if d.kind == "value":
            values = o.vocabulary_by_name[d.type].values
            assert values, d.name
            assert all(v.symbol == v.symbol.lower() for v in values)


def test_robot_actions_keep_the_original_vocabulary(o):
    assert [a.name for a in o.actions] == [
        "SayText",
        "PointAt",
        "LookInDirection",
        "SetEyes",
        "TiltHead",
        "Blink",  # not the original's: added for the reactive layer (docs/reactive.md)
        "Pause",
    ]
    assert o.action_by_name["Blink"].channel == "eyes" and not o.action_by_name["Blink"].args
    look = o.action_by_name["LookInDirection"]
    assert [p.type for p in look.params] == ["look-direction"]
    wire = {v.value for v in o.symbols("look-direction").values()}
    assert wire == {
        "upperLeft",
        "up",
        "upperRight",
        "left",
        "center",
        "right",
        "lowerLeft",
        "down",
        "lowerRight",
    }
    assert {v.value for v in o.symbols("point-direction").values()} >= wire | {
        "upwards",
        "straightOut",
        "default",
    }
    assert [w.type for w in o.action_by_name["Pause"].args] == ["integer"]


def test_duration_symbols_render_to_integers_in_range(o):
    assert o.duration_ms("ms300") == 300
    assert o.duration_ms("ms0") == 0
    assert o.duration_ms("ms99999") is None
    assert o.duration_ms("300") is None


def test_state_to_facts_with_defaults(o):
    facts = o.facts({"level": 3, "rapport": "low"})
    assert ("level", "l3") in facts and ("rapport", "low") in facts
    assert ("affect", "positive") in facts and ("gaze", "task") in facts  # defaults
    assert o.facts({"level": "3"}) == o.facts({"level": "l3"}) == o.facts({"level": 3})


def test_next_move_in_every_spelling(o):
    as_text = o.facts({"level": 4, "next-move": "small-blue-triangle spin clockwise"})
    as_dict = o.facts(
        {"level": 4, "next-move": {"piece": "small-blue-triangle", "move": "spin", "target": "clockwise"}}
    )
    assert as_text == as_dict
    assert ("needs-to-be", "small-blue-triangle", "spin", "clockwise") in as_text
    flip = o.facts({"level": 4, "next-move": ["yellow-square flip", "small-pink-triangle find"]})
    assert ("needs-to-be", "yellow-square", "flip", "nothing") in flip
    assert ("needs-to-be", "small-pink-triangle", "find", "nothing") in flip


@pytest.mark.parametrize(
    ("state", "expected"),
    [
        ({}, "'level' is required"),
        ({"level": 5}, "'level' cannot be 5"),
        ({"level": 2, "mood": "sad"}, "unknown state descriptor 'mood'"),
        ({"level": 2, "rapport": "medium"}, "'rapport' cannot be 'medium'"),
        ({"level": 2, "next-move": "blue-thing spin clockwise"}, "piece cannot be 'blue-thing'"),
        ({"level": 2, "next-move": "yellow-square spin yellow-square"}, "'spin' takes a rotation"),
        ({"level": 2, "next-move": "yellow-square flip left"}, "'flip' takes no target"),
        ({"level": 2, "next-move": 7}, "'next-move' cannot be 7"),
    ],
)
def test_states_outside_the_ontology_are_named(o, state, expected):
    with pytest.raises(StateError) as err:
        o.facts(state)
    assert expected in str(err.value)


def test_every_problem_is_reported_at_once(o):
    with pytest.raises(StateError) as err:
        o.facts({"level": 9, "gaze": "sideways", "x": 1})
    assert len(err.value.problems) == 3


def test_exports_are_up_to_date(o):
    for name, text in onto.exports(o).items():
        assert (onto.SCHEMA_DIR / name).read_text() == text, (
            f"run `python -m shared.ontology export` ({name})"
        )


def test_state_schema_lists_every_descriptor(o):
    schema = onto.state_schema(o)
    assert set(schema["properties"]) == {d.name for d in o.descriptors}
    assert schema["required"] == ["level"]
    assert schema["additionalProperties"] is False
    assert 3 in schema["properties"]["level"]["enum"]


def test_action_script_schema_types_each_argument(o):
    schema = onto.action_script_schema(o)
    items = {
        i["properties"]["name"]["const"]: i for i in schema["properties"]["actionList"]["items"]["oneOf"]
    }
    pause = items["Pause"]["properties"]["args"]["prefixItems"]
    assert pause == [{"type": "integer", "minimum": 0, "maximum": 10000}]
    look = items["LookInDirection"]["properties"]["args"]["prefixItems"][0]
    assert "upperLeft" in look["enum"]
    assert set(schema["properties"]["intent"]["enum"]) == {i.name for i in o.intents}
    json.dumps(schema)


def test_ontology_file_schema_is_msgspecs():
    assert onto.ontology_schema() == msgspec.json.schema(onto.Ontology)


def test_turtle_opens_as_owl(o):
    g = Graph().parse(data=onto.turtle(o), format="turtle")
    sar = o.meta.iri
    intent = URIRef(sar + "Intent")
    major = {s for s in g.subjects(RDFS.subClassOf, intent)}
    assert len(major) == 8
    assert (URIRef(sar + "ReconcileBelief"), RDFS.subClassOf, URIRef(sar + "Inform")) in g
    assert (URIRef(sar + "SayText"), RDF.type, OWL.Class) in g
    levels = set(g.subjects(RDF.type, URIRef(sar + "HelpLevel")))
    assert len(levels) == 4
    assert (URIRef(sar.rstrip("#")), RDF.type, OWL.Ontology) in g


def test_bad_ontology_files_are_rejected(tmp_path):
    broken = tmp_path / "o.toml"
    text = onto.ONTOLOGY_FILE.read_text().replace('speech-act = "directive"', 'speech-act = "shouting"', 1)
    broken.write_text(text)
    with pytest.raises(ValueError, match="unknown speech act shouting"):
        onto.load(broken)
    broken.write_text(text.replace("[ontology]", "[ontology]\nsurprise = 1"))
    with pytest.raises(ValueError):
        onto.load(broken)


def test_the_export_command_checks_the_files_on_disk(tmp_path, monkeypatch, capsys):
    assert onto.main(["export", "--check"]) == 0
    assert "up to date" in capsys.readouterr().out
    stale = tmp_path / "schemas"
    stale.mkdir()
    (stale / "state.schema.json").write_text("{}\n")
    monkeypatch.setattr("shared.ontology.export.SCHEMA_DIR", stale)
    assert onto.main(["export", "--check"]) == 1
    assert "out of date: state.schema.json" in capsys.readouterr().err


def test_every_public_name_is_there_from_the_package():
    for name in onto.__all__:
        assert getattr(onto, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        onto.nothing  # noqa: B018
