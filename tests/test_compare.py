"""`sar compare`: one script on the simulated Misty and the simulated NAO, through their bridges' drivers.

The CLI runs a handful of scripts (files in the paper's format, and planned ones); then the behaviours of
the tangram model go through both robots, at 1/20 of real time. Every distinct behaviour of the census
(7158) would take most of an hour on two cores, so by default a fixed sample runs: every 80th behaviour
plus each intent's longest; ``SAR_COMPARE_CENSUS=1`` runs them all.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import pytest

from sar import robots as registry
from sar.commands.compare import census_scripts, simulated
from services.simrobot.driver import StandInDriver
from shared.compare import MAX_START_DIFF, Comparison, SimulatedRobot, as_script, compare, simulated_robots
from shared.messages import Action, ActionScript
from shared.script_runner import Driver

# runs the compare harness: two simulated robots per test, their start times held to milliseconds, so
# not beside other tests (serial: after make's parallel workers)
pytestmark = [pytest.mark.slow, pytest.mark.serial]

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = tuple(r.name for r in simulated())  # every robot of the registry that runs simulated
# The robots held to the 50 ms (the other robots, to the bound they meet today: see the test).
WITHIN_50_MS = ("misty", "nao")
OTHER_ROBOTS_START_BOUND = 0.15
ALL_FINISHED = ", ".join(f"{name} finished" for name in ROBOTS)
SCALE = 0.01
# The behaviours run at 1/20 of real time: faster squeezes their Pauses (200 ms → 2 ms at 1/100) toward
# the robots' own reply times (a Misty HTTP call takes 0.5–1 ms, several when commands come together), so
# a part's commands, which go one after another, pile up as they never would at real speed and the test
# would measure the squeeze.
BEHAVIOUR_SCALE = 0.05


def sar_compare(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    """``sar compare ARGS`` on every robot of the registry, so its consistency is checked at the bound the
    slowest robot is held to (``OTHER_ROBOTS_START_BOUND``; an explicit ``--max-diff`` in ARGS wins)."""
    bound = ("--max-diff", f"{OTHER_ROBOTS_START_BOUND * 1000:g}")
    return subprocess.run(
        [sys.executable, "-m", "sar.cli", "compare", *bound, *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def paper(tmp_path: Path, *actions: tuple[str, list[object]], intent: str = "instruct") -> Path:
    path = tmp_path / "script.json"
    body = {
        "intent": intent,
        "description": "test",
        "actionList": [{"name": n, "args": a} for n, a in actions],
    }
    path.write_text(json.dumps(body))
    return path


def results(done: subprocess.CompletedProcess[str]) -> list[dict[str, object]]:
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]


# ---- the CLI ---------------------------------------------------------------------------------------
def test_a_script_runs_alike_on_both_robots_and_the_report_names_the_calls(tmp_path: Path) -> None:
    script = paper(
        tmp_path,
        ("SayText", ["Try the big triangle."]),
        ("LookInDirection", ["left"]),
        ("PointAt", ["down", "right"]),
        ("Pause", [300]),
        ("SetEyes", ["happy"]),
    )
    done = sar_compare(str(script), "--scale", "0.1")
    assert done.returncode == 0, done.stdout + done.stderr
    out = done.stdout
    assert "POST tts/speak" in out and "ALTextToSpeech.say('Try the big triangle.')" in out
    assert "POST head" in out and "ALMotion.angleInterpolation" in out
    assert "POST images/display" in out and "ALLeds.fadeRGB" in out
    assert ALL_FINISHED in out and "consistent" in out


def test_json_gives_times_calls_and_the_nao_substitution_for_tilthead(tmp_path: Path) -> None:
    script = paper(tmp_path, ("TiltHead", ["left", "small"]), ("SayText", ["Hello."]))
    done = sar_compare(str(script), "--scale", "0.1", "--json")
    assert done.returncode == 0, done.stdout + done.stderr
    (result,) = results(done)
    tilt = result["actions"][0]
    misty, nao = tilt["robots"]["misty"], tilt["robots"]["nao"]
    assert misty["substitute"] == [] and misty["events"] == ["started", "completed"]
    assert nao["substitute"] == [{"name": "LookInDirection", "args": ["lowerLeft"]}]
    assert nao["events"] == ["substituted", "started", "completed"]
    assert misty["calls"][0]["robot"][0].startswith("POST head")
    assert nao["calls"][0]["robot"][0].startswith("ALMotion.angleInterpolation")
    for o in (misty, nao):
        assert 0 <= o["started_ms"] <= o["completed_ms"]
    assert tilt["start_diff_ms"] <= MAX_START_DIFF * 1000
    assert result["problems"] == []


def test_a_planned_behaviour_runs_on_both(tmp_path: Path) -> None:
    done = sar_compare(
        "--intent", "instruct", "--state", "level=3", "--scale", "0.05", "--json", "--robots", *WITHIN_50_MS
    )
    (result,) = results(done)
    assert result["intent"] == "instruct" and result["actions"]
    assert result["script"] == dict.fromkeys(WITHIN_50_MS, "finished")
    assert result["problems"] == [] and result["max_start_diff_ms"] <= MAX_START_DIFF * 1000
    assert done.returncode == 0, done.stderr


def test_an_action_that_fails_on_the_robots_fails_the_comparison(tmp_path: Path) -> None:
    script = paper(tmp_path, ("SayText", ["Hi."]), ("LookInDirection", ["sideways"]))
    done = sar_compare(str(script), "--scale", "0.1")
    assert done.returncode == 1, done.stdout + done.stderr
    assert "PROBLEM: action 1 failed on misty" in done.stdout
    assert "PROBLEM: action 1 failed on nao" in done.stdout


def test_an_impossible_start_tolerance_fails_the_comparison(tmp_path: Path) -> None:
    script = paper(tmp_path, ("SayText", ["One."]), ("SayText", ["Two, and more."]))
    done = sar_compare(str(script), "--scale", "0.1", "--max-diff", "0")
    assert done.returncode == 1, done.stdout + done.stderr
    assert "ms apart" in done.stdout


def test_the_simulators_may_run_each_in_a_process_of_its_own(tmp_path: Path) -> None:
    script = paper(
        tmp_path,
        ("SayText", ["One."]),
        ("LookInDirection", ["up"]),
        ("Pause", [200]),
        ("SayText", ["Two, and more."]),
    )
    done = sar_compare(str(script), "--scale", "0.1", "--simulators", "processes")
    assert done.returncode == 0, done.stdout + done.stderr
    assert ALL_FINISHED in done.stdout and "consistent" in done.stdout
    assert "clamped" not in done.stdout


def test_bad_input_is_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert sar_compare(str(bad)).returncode == 2
    assert sar_compare().returncode == 2  # nothing to compare
    # the bridges' reader: a misspelt field is named, not read as an empty script
    misspelt = tmp_path / "misspelt.json"
    misspelt.write_text(json.dumps({"intent": "instruct", "description": "d", "actionlist": []}))
    done = sar_compare(str(misspelt))
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip() == (
        f"error: {misspelt}: bad PaperScript at $.actionlist: Object contains unknown field `actionlist`"
    )


# ---- the harness ----------------------------------------------------------------------------------
def test_the_harness_compares_whatever_robots_its_caller_names() -> None:
    """The harness knows no robot: here two stand-ins (no simulator, no protocol) are compared."""

    async def stand_in(*_: object) -> Driver:
        return StandInDriver()

    robots = [SimulatedRobot(name, stand_in, lambda _: []) for name in ("left", "right")]
    script = as_script(
        "instruct",
        "two stand-ins",
        [Action("SetEyes", ("happy",)), Action("Pause", (100,)), Action("SayText", ("Hi there.",))],
    )

    async def run() -> Comparison:
        async with simulated_robots(robots) as made:
            return await compare(made, script)

    c = asyncio.run(run())
    assert c.script_status == {"left": "finished", "right": "finished"} and c.problems() == []
    eyes, pause, say = c.actions
    assert [call.text() for call in eyes.robots["left"].calls] == ["set_eyes('happy')"]
    assert pause.robots["right"].calls == [] and pause.robots["right"].statuses == ["started", "completed"]
    for o in say.robots.values():  # due after the Pause, on each robot's own clock
        assert o.started is not None and o.started >= 0.1 - 0.005 and o.completed is not None
    assert say.start_diff is not None and say.start_diff <= MAX_START_DIFF


# ---- the model's behaviours ------------------------------------------------------------------------
def _sample() -> list[tuple[str, ActionScript]]:
    every = [(intent, script) for intent, _, script in census_scripts()]
    if os.environ.get("SAR_COMPARE_CENSUS") == "1":
        return every
    picked = {i for i in range(0, len(every), 80)}
    longest: dict[str, int] = {}
    for i, (intent, script) in enumerate(every):
        best = longest.get(intent)
        if best is None or len(script.actionList) > len(every[best][1].actionList):
            longest[intent] = i
    return [every[i] for i in sorted(picked | set(longest.values()))]


@pytest.fixture(scope="module")
def behaviours() -> list[Comparison]:
    async def run_all() -> list[Comparison]:
        async with simulated_robots(simulated(), BEHAVIOUR_SCALE) as robots:
            return [await compare(robots, script, BEHAVIOUR_SCALE) for _, script in _sample()]

    return asyncio.run(run_all())


def test_the_sample_covers_every_intent(behaviours: list[Comparison]) -> None:
    intents = {script.intent for _, _, script in census_scripts()}
    assert {c.script.intent for c in behaviours} == intents


def test_no_behaviour_loses_or_fails_an_action_on_either_robot(behaviours: list[Comparison]) -> None:
    assert [(c.script.intent, c.lost()) for c in behaviours if c.lost()] == []
    assert [(c.script.intent, c.failed()) for c in behaviours if c.failed()] == []
    assert all(c.script_status == dict.fromkeys(ROBOTS, "finished") for c in behaviours)


def test_substitutions_are_reported_as_each_robot_declares(behaviours: list[Comparison]) -> None:
    """Each robot substitutes exactly what its registry entry says (NAO: TiltHead, no head roll) and
    skips none of the model's actions."""
    entries = registry.registry()
    for c in behaviours:
        for a in c.actions:
            for robot, o in a.robots.items():
                assert not o.skipped, (robot, a.action)
                assert bool(o.substitute) == (a.action.name in entries[robot].substitutes), (robot, a.action)


def test_the_robots_get_what_a_real_robot_would_and_nothing_is_clamped(behaviours: list[Comparison]) -> None:
    """Simulated time runs 20 times faster, but the commands are a robot's: Misty's head and arm moves
    carry their real Durations (its driver waits them out on the faster clock), none below Misty's 0.1 s
    minimum, so nothing is clamped."""
    assert [(c.script.intent, c.clamps) for c in behaviours if c.clamps] == []
    raw = [r for c in behaviours for a in c.actions for call in a.robots["misty"].calls for r in call.raw]
    moves = [r for r in raw if r.startswith(("POST head ", "POST arms/set "))]
    assert moves and all(re.search(r"'Duration': (0\.6|0\.4|0\.8)\b", r) for r in moves), moves[:5]


def spread(c: Comparison, robots: Sequence[str]) -> float:
    """The largest spread of ``robots``' start times over the actions of one comparison."""
    spreads = [0.0]
    for a in c.actions:
        starts = [a.robots[r].started for r in robots]
        if all(s is not None for s in starts):
            spreads.append(max(starts) - min(starts))  # type: ignore[type-var, operator]
    return max(spreads)


def late_twice(behaviours: list[Comparison], robots: Sequence[str], limit: float) -> tuple[list, dict]:
    """The behaviours over ``limit`` on a first run, and those over it again when run once more (start
    times are wall time on a shared machine)."""
    late = [c.script for c in behaviours if spread(c, robots) > limit]

    async def rerun() -> list[Comparison]:
        async with simulated_robots(simulated(), BEHAVIOUR_SCALE) as pool:
            return [await compare(pool, script, BEHAVIOUR_SCALE) for script in late]

    again = asyncio.run(rerun()) if late else []
    still = {
        (c.script.intent, c.script.description): spread(c, robots) for c in again if spread(c, robots) > limit
    }
    return late, still


def test_misty_and_nao_start_every_action_of_every_sampled_behaviour_within_50_ms(
    behaviours: list[Comparison],
) -> None:
    late, still = late_twice(behaviours, WITHIN_50_MS, MAX_START_DIFF)
    assert still == {}
    assert len(late) <= len(behaviours) // 20, f"{len(late)} of {len(behaviours)} needed a second run"


def test_every_other_robot_starts_within_its_stated_bound_of_misty_and_nao(
    behaviours: list[Comparison],
) -> None:
    """A robot that does not meet 50 ms yet (its page in docs/robots/ says why) has its starts
    held to the bound measured here, so a regression still fails."""
    for robot in set(ROBOTS) - set(WITHIN_50_MS):
        late, still = late_twice(behaviours, (*WITHIN_50_MS, robot), OTHER_ROBOTS_START_BOUND)
        assert still == {}, robot
        assert len(late) <= len(behaviours) // 20, f"{robot}: {len(late)} of {len(behaviours)} ran twice"


def test_compare_names_a_robot_that_is_not_registered() -> None:
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "sar.cli",
            "compare",
            "--intent",
            "confirm",
            "--state",
            "level=1",
            "--robots",
            "pepper",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert "--robots: no simulated robot pepper (there are: " in done.stderr
