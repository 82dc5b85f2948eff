"""The reactive layer: its rules as checked data, its state machine, and its arbitration with scripts.

The arbitration runs the real :class:`~shared.script_runner.ScriptRunner` and
:class:`~shared.reactive_arbiter.Arbiter` on the runner tests' fake robot and manual clock, so every time
asserted is exact. ``tests/test_reactive_stack.py`` runs the same over a real router with real processes.
"""

from __future__ import annotations

import asyncio
import tomllib
from collections.abc import Callable, Coroutine
from typing import Any

import pytest

from services.perception.signals import AT_TASK, AWAY, Signals
from services.reactive.core import Reactions, face_direction
from services.reactive.rules import RULES_FILE, RulesError, load_rules, parse_rules
from shared import ontology as onto
from shared.messages import (
    Action,
    ActionScript,
    Cancel,
    Face,
    MessageError,
    Percept,
    ReactiveAction,
    ReactiveEvent,
    decode,
    encode,
)
from shared.reactive_arbiter import SCRIPT_HOLDS, Arbiter, ScriptHolds
from shared.script_runner import ManualClock, ScriptRunner
from tests.test_script_runner import LOOK, ORIGIN, FakeDriver, pause, say, script

FINAL = {"completed", "dropped", "preempted", "cancelled", "failed"}


# ---- rules ---------------------------------------------------------------------------------------------
def rules_with(rule: dict[str, Any]) -> dict[str, Any]:
    return {"rule": [{"name": "r", "behaviour": "b", **rule}]}


def problems(rule: dict[str, Any]) -> list[str]:
    phrases = {"mm-hm": ("Mm-hm.",)}
    with pytest.raises(RulesError) as err:
        parse_rules(rules_with(rule), onto.load(), phrases)
    return err.value.problems


def test_the_default_rules_load_and_cover_every_behaviour() -> None:
    rules = load_rules()
    assert {r.behaviour for r in rules.rules} == {"gaze-following", "backchannel", "idle-motion", "blink"}
    assert {r.on for r in rules.rules} == {"gaze", "mutual-gaze", "speech-pause", "speaking", "idle"}
    assert all(r.max_per_minute > 0 and r.refractory_s > 0 for r in rules.rules)


def test_a_rule_that_does_not_fit_the_ontology_is_refused_naming_the_rule_and_the_value() -> None:
    assert problems({"on": "gaze", "do": [[["LookInDirection", "sideways"]]]}) == [
        "rule 'r' do[0][0]: LookInDirection direction 'sideways' is not one of center, down, left, lowerLeft, "
        "lowerRight, right, up, upperLeft, upperRight"
    ]
    (unknown,) = problems({"on": "gaze", "do": [[["Wink"]]]})
    assert unknown.startswith("rule 'r' do[0][0]: 'Wink' is not an ontology action (known: SayText,")
    assert problems({"on": "idle", "after-s": 1, "do": [[["SetEyes", "{looking}"]]]}) == [
        "rule 'r' do[0][0]: SetEyes emotion: {looking} is not known when on = 'idle'",
        "rule 'r' do[0][0]: SetEyes emotion: {looking} is a look direction, and 'emotion' takes none",
    ]
    assert problems({"on": "gaze", "do": [[["SayText", "@nope"]]]}) == [
        "rule 'r' do[0][0]: SayText text: phrase 'nope' is not in the lexicon"
    ]
    assert problems({"on": "gaze", "when-busy": "hold", "do": [[["Pause", 20000]]]}) == [
        "rule 'r': a held reaction needs `hold-s` above 0",
        "rule 'r' do[0][0]: Pause milliseconds 20000 is not an integer in 0..10000",
        "rule 'r' do[0]: only Pauses: nothing for the robot to do",
    ]
    assert problems({"on": "speaking", "do": [[["TiltHead", "left"]]]}) == [
        "rule 'r': a 'speaking' rule needs `after-s`",
        "rule 'r' do[0][0]: TiltHead takes 2 argument(s) (direction, amount), got 1",
    ]
    (bad,) = problems({"on": "blinking", "do": [[["SetEyes", "happy"]]], "rate": 3})
    assert bad.startswith("rule 'r': Object contains unknown field `rate`")


def test_the_rules_file_says_what_it_could_not_read(tmp_path: Any) -> None:
    broken = tmp_path / "rules.toml"
    broken.write_text("[[rule]\n")
    with pytest.raises(RulesError, match=r"rules.toml: cannot read: "):
        load_rules(broken)


# ---- the state machine ---------------------------------------------------------------------------------
def reactions(seed: int = 1) -> Reactions:
    return Reactions(load_rules(), seed)


def fired(got: list[Any]) -> list[tuple[str, tuple[Action, ...]]]:
    return [(r.rule.name, r.actions) for r in got]


def test_gaze_following_looks_where_the_user_looks_and_at_their_face_when_they_look_at_the_robot() -> None:
    r = reactions()
    assert fired(r.observe(now=0.0, looking="lowerLeft")) == [
        ("follow-gaze", (Action("LookInDirection", ("lowerLeft",)),))
    ]
    assert r.observe(now=0.1, looking="lowerLeft") == []  # no change, no reaction
    r.observe(now=0.2, face=Face(yaw=20.0, pitch=-15.0))
    assert fired(r.observe(now=1.0, looking="robot")) == [
        ("meet-gaze", (Action("LookInDirection", ("upperLeft",)),))
    ]
    assert r.observe(now=1.1, looking="sideways") == []  # not a direction the ontology knows


def test_refractory_time_and_rate_limit_hold_back_a_rule() -> None:
    r = reactions()
    looks = ["down", "lowerLeft"]
    assert len(r.observe(now=0.0, looking="down")) == 1
    assert r.observe(now=0.2, looking="lowerLeft") == []  # within the 0.4 s refractory time
    assert r.suppressed["follow-gaze"] == 1
    sent = 1
    for i in range(200):  # a look every 0.5 s for 100 s: past refractory, but at most 40 a minute
        sent += len(r.observe(now=1.0 + i * 0.5, looking=looks[i % 2]))
    assert sent <= 40 * 2 + 1 and sent >= 80  # 40 in each sliding minute
    assert r.reacted["follow-gaze"] == sent


def test_backchannels_come_at_pauses_after_enough_speech_and_while_the_user_speaks_on() -> None:
    r = reactions()
    r.observe(now=0.0, speaking=True)
    assert r.observe(now=0.5, speaking=False) == []  # 0.5 s of speech: not enough to acknowledge
    r.observe(now=10.0, speaking=True)

    def backchannels(got: list[Any]) -> list[Any]:
        return [x for x in got if x.rule.behaviour == "backchannel"]

    assert backchannels(r.tick(11.0)) == []
    (nod,) = backchannels(r.tick(12.6))  # 2.6 s of speech without a pause
    assert nod.rule.name == "nod-along" and nod.moves_head
    (ack,) = r.observe(now=13.0, speaking=False)
    assert ack.rule.name == "acknowledge-pause"
    assert ack.actions in (
        (
            Action("LookInDirection", ("down",)),
            Action("Pause", (250,)),
            Action("LookInDirection", ("center",)),
        ),
        (Action("SayText", ("Mm-hm.",)),),
        (Action("SayText", ("Uh-huh.",)),),
    )


def test_idle_motion_comes_after_a_quiet_spell_only() -> None:
    r = reactions()
    r.observe(now=0.0, looking="down")  # moves the head

    def moves(got: list[Any]) -> list[Any]:
        return [x for x in got if x.rule.name == "idle-motion"]

    assert moves(r.tick(3.9)) == []
    (idle,) = moves(r.tick(4.0))
    assert idle.rule.name == "idle-motion" and idle.rule.when_busy == "drop"
    assert moves(r.tick(5.0)) == []


def test_an_idle_robot_blinks_within_its_rate_limit_and_refractory_time() -> None:
    r = reactions()
    r.observe(now=0.0, looking="down")  # moves the head
    blinks, done = [], set()
    for i in range(1, 1201):  # two minutes of ticks, the user still
        for x in r.tick(i * 0.1):
            if x.rule.name == "idle-blink":
                blinks.append(round(i * 0.1, 1))
                done.add(x.actions)
    (rule,) = (x for x in r.rules.rules if x.name == "idle-blink")
    assert rule.behaviour == "blink" and rule.when_busy == "drop"
    assert blinks[0] == 2.0  # after a quiet spell of after-s
    assert all(b - a >= rule.refractory_s for a, b in zip(blinks, blinks[1:], strict=False))
    assert 2 * 10 <= len(blinks) <= 2 * rule.max_per_minute  # it keeps blinking, within its limit
    assert r.suppressed["idle-blink"] > 0  # its limits held it back in between
    assert r.reacted["idle-motion"] > 0  # and the idle motion still comes: each idle rule its own clock
    assert done == {(Action("Blink", ()),)}


def test_the_same_seed_and_calls_give_the_same_reactions() -> None:
    def session(seed: int) -> list[Any]:
        r, out = reactions(seed), []
        for i in range(400):
            out += fired(r.observe(now=i * 0.5, speaking=i % 7 < 4, looking=["down", "robot"][i % 11 < 3]))
            out += fired(r.tick(i * 0.5 + 0.25))
        return out

    assert session(3) == session(3)
    assert session(3) != session(4)


def test_face_direction() -> None:
    assert face_direction(None) == "center"
    assert face_direction(Face(yaw=5, pitch=5)) == "center"
    assert face_direction(Face(yaw=30, pitch=0)) == "left"
    assert face_direction(Face(yaw=-30, pitch=20)) == "lowerRight"
    assert face_direction(Face(yaw=0, pitch=-20)) == "up"


# ---- messages and the simulated user ----------------------------------------------------------------
def test_percepts_and_reactive_messages_round_trip_and_refuse_what_is_empty() -> None:
    p = Percept(origin=ORIGIN, source="tangram", speaking=True, face=Face(yaw=1.0, pitch=2.0))
    assert decode(encode(p), Percept) == p
    with pytest.raises(MessageError, match="a percept says at least one of speaking, looking, face"):
        decode(
            encode(p)
            .replace(b'"speaking":true', b'"speaking":null')
            .replace(b'"face":{"yaw":1.0,"pitch":2.0}', b'"face":null'),
            Percept,
        )
    with pytest.raises(MessageError, match=r"\$.actionList"):
        decode(
            encode(reactive(LOOK)).replace(
                b'"actionList":[{"name":"LookInDirection","args":["left"]}]', b'"actionList":[]'
            ),
            ReactiveAction,
        )


def test_the_simulated_user_s_percepts_are_seeded_and_fit_the_ontology() -> None:
    looks = {str(v.value) for v in onto.load().symbols("look-direction").values()} | {"robot"}

    def run(seed: int) -> list[Any]:
        signals, out = Signals(seed), []
        for i in range(600):
            out.append(signals.step(["task", "robot", "away"][(i // 40) % 3]))
        return out

    got = run(5)
    assert got == run(5) and got != run(6)
    seen = [s for s in got if s is not None]
    assert {s.looking for s in seen if s.looking} <= looks
    assert {s.looking for s in seen if s.looking} >= {"robot", *AT_TASK[:1]} and set(AWAY) & {
        s.looking for s in seen
    }
    speech = [s.speaking for s in seen if s.speaking is not None]
    assert speech.count(True) >= 10 and speech.count(False) >= 10  # turns, and pauses after them


# ---- arbitration with scripts ---------------------------------------------------------------------------
def reactive(
    *actions: Action, rule: str = "follow-gaze", when_busy: str = "drop", hold_ms: int = 0, priority: int = 0
) -> ReactiveAction:
    return ReactiveAction(
        origin=ORIGIN,
        robot="fake",
        rule=rule,
        behaviour="test",
        actionList=actions,
        when_busy=when_busy,
        hold_ms=hold_ms,
        priority=priority,
    )  # type: ignore[arg-type]


class Stage:
    """A runner and an arbiter on one fake robot and a manual clock, as a bridge puts them together."""

    def __init__(self, holds: ScriptHolds | None = None) -> None:
        self.clock = ManualClock()
        self.driver = FakeDriver(self.clock)
        self.reactive: list[tuple[float, ReactiveEvent]] = []
        self.events: list[tuple[float, Any]] = []
        self.arbiter = Arbiter(
            self.driver,
            robot="fake",
            origin=ORIGIN,
            clock=self.clock,
            emit=lambda e: self.reactive.append((round(self.clock.time(), 3), e)),
            **({"script_holds": holds} if holds else {}),
        )
        self.runner = ScriptRunner(
            self.driver,
            robot="fake",
            origin=ORIGIN,
            clock=self.clock,
            emit=lambda e: self.events.append((round(self.clock.time(), 3), e)),
            parts=self.arbiter,
        )

    def statuses(self, action: ReactiveAction) -> list[tuple[float, str]]:
        return [(t, e.status) for t, e in self.reactive if e.action_id == action.id]

    def event(self, action: ReactiveAction, status: str) -> ReactiveEvent:
        return next(e for _, e in self.reactive if e.action_id == action.id and e.status == status)

    def every_reaction_ended_once(self) -> bool:
        ids = {e.action_id for _, e in self.reactive}
        return all(sum(e.status in FINAL for _, e in self.reactive if e.action_id == i) == 1 for i in ids)


def stage(test: Callable[[Stage], Coroutine[Any, Any, None]], holds: ScriptHolds | None = None) -> Stage:
    """``test`` on a :class:`Stage` whose arbiter has the policy ``holds`` (None: the default)."""

    async def main() -> Stage:
        s = Stage(holds)
        worker = asyncio.create_task(s.runner.run())
        try:
            await test(s)
        finally:
            await s.runner.close()
            await asyncio.wait_for(worker, 2)
        return s

    return asyncio.run(main())


NOD = (Action("LookInDirection", ("down",)), Action("Pause", (250,)), Action("LookInDirection", ("center",)))


def test_a_reaction_runs_at_once_on_an_idle_robot() -> None:
    nod = reactive(*NOD)

    async def body(s: Stage) -> None:
        s.arbiter.submit(nod)
        await s.clock.advance(2)

    s = stage(body)
    assert s.statuses(nod) == [(0.0, "started"), (0.75, "completed")]
    assert s.driver.calls == [(0.0, "look_in_direction(down)"), (0.25, "look_in_direction(center)")]
    assert s.event(nod, "started").parts == ("head",)


def test_a_script_takes_the_head_from_a_reaction_at_once_and_its_first_action_is_not_delayed() -> None:
    nod = reactive(*NOD)
    planned = script(LOOK, pause(500), say("hello there"))

    async def body(s: Stage) -> None:
        s.arbiter.submit(nod)
        await s.clock.advance(0.1)
        s.runner.submit(planned)
        await s.clock.advance(3)

    s = stage(body)
    assert s.statuses(nod) == [(0.0, "started"), (0.1, "preempted")]
    assert s.event(nod, "preempted").by == planned.id
    # the script's look goes out when it is due (0.1), and the nod's second look never goes out
    assert s.driver.calls == [
        (0.0, "look_in_direction(down)"),
        (0.1, "look_in_direction(left)"),
        (0.6, "say_text(hello there)"),
    ]


def _script_beside_reactions(holds: ScriptHolds | None) -> tuple[Stage, ActionScript, list[ReactiveAction]]:
    planned = script(LOOK, pause(1000))
    reactions = [
        reactive(LOOK),
        reactive(LOOK, when_busy="hold", hold_ms=3000, rule="meet-gaze"),
        reactive(Action("SetEyes", ("happy",)), rule="eyes"),
        reactive(Action("Blink", ()), rule="idle-blink", when_busy="hold", hold_ms=3000),
    ]

    async def body(s: Stage) -> None:
        s.runner.submit(planned)
        await s.clock.advance(0.2)
        for action in reactions:
            s.arbiter.submit(action)
        await s.clock.advance(3)

    return stage(body, holds), planned, reactions


def test_by_default_a_script_holds_every_part_while_it_runs_and_reactions_resume_after() -> None:
    assert SCRIPT_HOLDS == "every-part"
    s, planned, (dropped, held, eyes, blink) = _script_beside_reactions(None)
    assert s.statuses(dropped) == [(0.2, "dropped")]
    assert s.event(dropped, "dropped").reason == f"part busy: head ({planned.id}) used by a script"
    assert s.statuses(held) == [(0.2, "held"), (1.0, "started"), (1.5, "completed")]  # once the script ends
    # the eyes, which this script leaves alone, are the script's too while it runs: no reactive command
    # goes to the robot between a script's start and its end
    assert s.statuses(eyes) == [(0.2, "dropped")]
    assert s.event(eyes, "dropped").reason == f"part busy: eyes ({planned.id}) used by a script"
    assert s.statuses(blink) == [(0.2, "held"), (1.0, "started"), (1.0, "completed")]
    reactive_calls = [(t, c) for t, c in s.driver.calls if c != "look_in_direction(left)" or t != 0.0]
    assert all(t >= 1.0 for t, _ in reactive_calls), s.driver.calls
    assert s.every_reaction_ended_once()


def test_with_its_parts_a_script_holds_only_the_parts_it_uses() -> None:
    s, planned, (dropped, held, eyes, blink) = _script_beside_reactions("its-parts")
    assert s.statuses(dropped) == [(0.2, "dropped")]
    assert s.event(dropped, "dropped").reason == f"part busy: head ({planned.id}) used by a script"
    assert s.statuses(held) == [(0.2, "held"), (1.0, "started"), (1.5, "completed")]  # once the script ends
    # the eyes, a part the script leaves alone, go on being the reactions': the blink takes them from
    # the eye change that came just before it, and runs while the script does
    assert s.statuses(eyes) == [(0.2, "preempted")] and s.event(eyes, "preempted").by == blink.id
    assert s.statuses(blink) == [(0.2, "started"), (0.2, "completed")]
    assert (0.2, "blink()") in s.driver.calls
    assert s.every_reaction_ended_once()


def test_a_held_reaction_goes_when_it_waited_too_long_and_the_newest_of_a_rule_replaces_the_older() -> None:
    planned = script(LOOK, pause(2000))
    first, second = (reactive(LOOK, when_busy="hold", hold_ms=500) for _ in range(2))
    third = reactive(Action("LookInDirection", ("down",)), when_busy="hold", hold_ms=500)

    async def body(s: Stage) -> None:
        s.runner.submit(planned)
        await s.clock.advance(0.1)
        s.arbiter.submit(first)
        await s.clock.advance(0.1)
        s.arbiter.submit(second)
        await s.clock.advance(1.0)
        s.arbiter.submit(third)
        await s.clock.advance(3)

    s = stage(body)
    assert s.statuses(first) == [(0.1, "held"), (0.2, "dropped")]
    assert s.event(first, "dropped").reason == f"superseded by {second.id}"
    assert s.statuses(second) == [(0.2, "held"), (0.7, "dropped")]
    assert s.event(second, "dropped").reason == "held longer than 500 ms"
    assert s.statuses(third) == [(1.2, "held"), (1.7, "dropped")]


def test_a_reaction_that_speaks_is_silenced_before_the_script_speaks() -> None:
    ack = reactive(say("mm hm mm hm mm hm"))
    planned = script(say("let me help"))

    async def body(s: Stage) -> None:
        s.arbiter.submit(ack)
        await s.clock.advance(0.1)
        s.runner.submit(planned)
        await s.clock.advance(2)

    s = stage(body)
    assert s.statuses(ack) == [(0.0, "started"), (0.1, "preempted")]
    assert [c for _, c in s.driver.calls] == [
        "say_text(mm hm mm hm mm hm)",
        "stop_speech",
        "say_text(let me help)",
    ]
    assert s.arbiter.counts.speech_stops == 1


def test_between_reactions_the_newer_wins_unless_the_running_one_ranks_higher() -> None:
    low, high, later = reactive(*NOD), reactive(*NOD, priority=40), reactive(LOOK, priority=10)

    async def body(s: Stage) -> None:
        s.arbiter.submit(low)
        await s.clock.advance(0.1)
        s.arbiter.submit(high)
        await s.clock.advance(0.1)
        s.arbiter.submit(later)
        await s.clock.advance(2)

    s = stage(body)
    assert s.statuses(low) == [(0.0, "started"), (0.1, "preempted")]
    assert s.event(low, "preempted").by == high.id
    assert s.statuses(high) == [(0.1, "started"), (0.85, "completed")]
    assert s.statuses(later) == [(0.2, "dropped")]


def test_a_cancel_of_everything_stops_scripts_and_reactions_and_the_robot_stays_still_a_while() -> None:
    planned = script(LOOK, pause(2000))
    blink = reactive(Action("SetEyes", ("happy",)), Action("Pause", (1000,)), Action("SetEyes", ("default",)))
    held = reactive(LOOK, when_busy="hold", hold_ms=5000)
    soon, later = reactive(LOOK), reactive(LOOK)
    cancel = Cancel(origin=ORIGIN, robot="fake")

    async def body(s: Stage) -> None:
        s.runner.submit(planned)
        await s.clock.advance(0.1)
        s.arbiter.submit(blink)
        s.arbiter.submit(held)
        await s.clock.advance(0.1)
        s.runner.cancel(cancel)
        await s.clock.advance(1.0)
        s.arbiter.submit(soon)
        await s.clock.advance(1.5)
        s.arbiter.submit(later)
        await s.clock.advance(1)

    s = stage(body, "its-parts")  # so that the blink runs beside the script (the cancel is the same in both)
    assert s.statuses(blink)[-1] == (0.2, "cancelled") and s.event(blink, "cancelled").by == cancel.id
    assert s.statuses(held) == [(0.1, "held"), (0.2, "cancelled")]
    assert s.statuses(soon) == [(1.2, "dropped")]
    assert s.event(soon, "dropped").reason == f"quiet after cancel {cancel.id}"
    assert s.statuses(later) == [(2.7, "started"), (3.2, "completed")]  # 2 s after the cancel
    assert "set_eyes(default)" not in [c for _, c in s.driver.calls]
    assert s.every_reaction_ended_once()


def test_a_reaction_the_robot_cannot_do_is_dropped_saying_why() -> None:
    point = reactive(Action("PointAt", ("downwards", "left")))

    async def body(s: Stage) -> None:
        s.driver.actions = frozenset({"SayText", "LookInDirection"})
        s.arbiter.submit(point)
        await s.clock.advance(1)

    s = stage(body)
    assert s.statuses(point) == [(0.0, "dropped")]
    assert s.event(point, "dropped").reason == "unsupported: fake cannot PointAt"


def test_the_rules_file_parses_as_plain_toml() -> None:  # the file's comments describe every key it uses
    data = tomllib.loads(RULES_FILE.read_text())
    text = RULES_FILE.read_text()
    keys = {k for rule in data["rule"] for k in rule} - {"name"}
    assert all(f"#   {k}" in text for k in keys), keys
