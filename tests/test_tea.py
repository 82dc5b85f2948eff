"""The tea domain, a second task on the one social library: registered, counted, planned for every
robot, its simulated user, and a whole session over a real router.

The key property of the issue: the tea domain plans with ``hddl/social.hddl`` exactly as tangram does,
unchanged (the digest below is the file's on main when the tea domain was added).
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
from collections import Counter
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import replace
from pathlib import Path

import pytest

from sar import robots as registry
from sar.commands.compare import census_scripts, simulated
from sar.commands.up import Robots, Service, free_port, robot_services
from services.decider.rules import load_rules, rules_file
from services.perception.__main__ import SESSIONS
from services.perception.sdk import check_facts
from services.perception.tea import NEEDS, TIMED, TeaSession, TeaTemperament
from services.planner import behaviour as B
from services.planner.behaviour.enumeration import state_space
from services.planner.behaviour.models import SOCIAL, task_domain, task_domains
from services.planner.io.parser import load_domain
from shared import ontology as onto
from shared.bus import Bus
from shared.compare import Comparison, compare, simulated_robots
from shared.keys import ANY
from shared.messages import ActionEvent, ActionScript, Event, Intent, Outcome, ScriptEvent, StateUpdate
from shared.security import DEFAULT_SOURCES
from shared.testing import ServiceProcess, run_service, start_router, wait_subscribed, wait_until

ROOT = Path(__file__).resolve().parents[1]
# sha256 of hddl/social.hddl on main (d17c43c) when the tea domain was written against it. A change to the
# library must keep both domains right: rerun this file and tests/test_models.py, then update the digest.
SOCIAL_SHA256 = "10fada2043cf252d0d61a8c16d540c31304cb2e9b7044b0c616249137ccc5de4"
TEA_COUNT = {"states": 5472, "plans": 23872, "unique": 5388, "first": 2112}
TANGRAM_COUNT = {"states": 5952, "plans": 33552, "unique": 7158, "first": 2175}
NS = "t-tea"


@pytest.fixture(scope="module")
def tea() -> B.BehaviourPlanner:
    return B.BehaviourPlanner.for_domain("tea")


def sar(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sar.cli", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )


# ---- the registry and the library ---------------------------------------------------------------------
def test_tangram_is_the_default_domain_and_every_domain_has_its_stack() -> None:
    domains = task_domains()
    assert list(domains)[0] == "tangram" and task_domain() == domains["tangram"]
    assert task_domain("tangram").models == B.MODELS and task_domain("tangram").lexicons == (B.LEXICON,)
    for name in domains:
        assert name in SESSIONS, f"{name}: no simulated user in services/perception"
        assert load_rules(rules_file(name)).situations, f"{name}: no decider rules"
        assert name in DEFAULT_SOURCES, f"{name}: a deployment has no perception role for it"
    with pytest.raises(ValueError, match=r"unknown task domain 'chess' \(known: tangram, tea\)"):
        task_domain("chess")


def test_the_tea_domain_plans_with_the_unchanged_social_library() -> None:
    assert hashlib.sha256(SOCIAL.read_bytes()).hexdigest() == SOCIAL_SHA256
    for domain in task_domains().values():
        assert domain.models[0] == SOCIAL, domain.name  # the one library file, composed first


def test_each_task_fills_only_the_do_turns_the_library_leaves_open() -> None:
    """The library's turns, gestures, skills and social intents are used as they are, never extended: a
    task gives methods only to the library's tasks without one (the Do Turns of the task-oriented intents
    and of follow-script), and the tea domain fills the same ones as tangram."""
    library = load_domain(SOCIAL)
    open_tasks = {t.name for t in library.tasks} - {m.task for m in library.methods}
    filled = {}
    for name, domain in task_domains().items():
        own = load_domain(domain.models[-1])
        filled[name] = {m.task for m in own.methods if m.task in {t.name for t in library.tasks}}
        assert {m.name for m in own.methods}.isdisjoint(m.name for m in library.methods), name
    assert filled["tea"] == filled["tangram"] == open_tasks
    assert "do-follow-script" in open_tasks and "take-turn" not in open_tasks


def test_the_tea_domain_uses_every_library_method_and_most_actions_come_from_it() -> None:
    done = sar("behaviours", "reuse", "--domain", "tea", "--json")
    assert done.returncode == 0, done.stderr
    r = json.loads(done.stdout)
    library_methods = len(load_domain(SOCIAL).methods)
    assert r["methods_declared"]["library"] == library_methods == r["methods_used"]["library"]
    assert r["library_methods_unused"] == [] and r["no_behaviour"] == 0
    assert r["actions"]["fraction"] > 0.8 and r["applications"]["fraction"] > 0.8
    text = sar("behaviours", "reuse", "--domain", "tea")
    assert (
        "robot actions emitted (`first`)" in text.stdout and "library methods never used: none" in text.stdout
    )


# ---- counted like tangram -----------------------------------------------------------------------------
def test_counts_are_stable_and_the_default_is_tangram() -> None:
    tea = json.loads(sar("behaviours", "count", "--domain", "tea", "--json").stdout)
    assert {k: tea[k] for k in TEA_COUNT} == TEA_COUNT
    assert all(i["no_behaviour"] == 0 for i in tea["intents"])
    default = sar("behaviours", "count", "--json")
    tangram = json.loads(default.stdout)
    assert {k: tangram[k] for k in TANGRAM_COUNT} == TANGRAM_COUNT
    named = json.loads(sar("behaviours", "count", "--domain", "tangram", "--json").stdout)
    for c in (tangram, named):
        del c["seconds"]
    assert named == tangram


def test_an_unknown_domain_is_a_clear_error() -> None:
    done = sar("behaviours", "count", "--domain", "chess")
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip() == "error: unknown task domain 'chess' (known: tangram, tea)"


# ---- planned on every robot ---------------------------------------------------------------------------
@pytest.mark.parametrize("robot", registry.names())
def test_every_tea_behaviour_is_done_or_substituted_by_every_robot(
    tea: B.BehaviourPlanner, robot: str
) -> None:
    """The planner addresses whichever robots are alive: each must perform or substitute every action of
    every tea behaviour (the `first` one of each census state, and every intent at every level)."""
    entry = registry.registry()[robot]
    can = entry.actions | entry.substitutes | {"Pause"}  # Pause is the runner's, on every robot
    situations = B.load_situations(task_domain("tea").situations)
    planned = Counter()
    for intent, state in state_space(tea, situations):
        behaviour = tea.plan(intent, state)
        assert behaviour.action_list, (intent, state)
        assert {a.name for a in behaviour.action_list} <= can, (robot, intent, state)
        planned[intent] += 1
    assert set(planned) == set(tea.intents)


def _sample(every: list[ActionScript]) -> list[ActionScript]:
    """Each intent's longest behaviour, and every 60th."""
    longest: dict[str, ActionScript] = {}
    for s in every:
        if s.intent not in longest or len(s.actionList) > len(longest[s.intent].actionList):
            longest[s.intent] = s
    return [*longest.values(), *every[::60]]


@pytest.mark.slow
def test_tea_behaviours_run_on_every_robot_through_its_driver_and_simulator() -> None:
    scripts = _sample([script for _, _, script in census_scripts(domain="tea")])
    scale = 0.05

    async def run_all() -> list[Comparison]:
        async with simulated_robots(simulated(), scale) as robots:
            return [await compare(robots, script, scale) for script in scripts]

    results = asyncio.run(run_all())
    names = {r.name for r in simulated()}
    assert names == set(registry.names())
    assert [(c.script.intent, c.lost(), c.failed()) for c in results if c.lost() or c.failed()] == []
    assert all(c.script_status == dict.fromkeys(names, "finished") for c in results)
    for c in results:
        for a in c.actions:
            assert not any(o.skipped for o in a.robots.values()), (c.script.intent, a.action)


# ---- the simulated user -------------------------------------------------------------------------------
def run(session: TeaSession, ticks: int, hear_every: int = 0, intent: str = "instruct") -> list:
    seen = []
    for tick in range(ticks):
        obs = session.step()
        if obs is not None:
            seen.append(obs)
        if hear_every and tick % hear_every == 0:
            session.hear(intent)
        if session.finished:
            break
    return seen


def test_the_same_seed_gives_the_same_tea_session() -> None:
    one, two = run(TeaSession(5), 3000, 20), run(TeaSession(5), 3000, 20)
    assert one == two and one != run(TeaSession(6), 3000, 20)


def test_a_tea_session_introduces_itself_then_does_every_step_in_order_to_the_end() -> None:
    ontology = onto.load()
    steps = list(ontology.symbols("tea-step"))
    kinds: Counter[str] = Counter()
    for seed in range(12):
        session = TeaSession(seed)
        seen = run(session, 5000, 25)
        assert session.finished, seed
        assert [o.facts["script-step"] for o in seen if "script-step" in o.facts] == [1, 2, 3, 4, 5, 6]
        due = [
            o.facts["tea-step"]
            for o in seen
            if "tea-step" in o.facts and o.facts.get("task-state") != "error"
        ]
        assert [s for i, s in enumerate(due) if i == 0 or s != due[i - 1]] == steps, seed
        assert seen[-1].facts == {"task-state": "done"}
        for o in seen:
            check_facts(o.facts, o.cleared, ontology)  # every value is the ontology's
            kinds.update(str(o.facts[k]) for k in ("task-state", "step-fault") if k in o.facts)
            if "needed-item" in o.facts:
                kinds["needed-item"] += 1
    # over a dozen users, every kind of event of the routine happens
    assert {"on-track", "waiting", "almost-done", "error", "done", "skipped", "twice", "too-soon"} <= set(
        kinds
    )
    assert kinds["needed-item"] > 0


def test_a_timed_step_makes_the_user_wait_and_an_item_may_be_missing() -> None:
    t = TeaTemperament(warm_up_ticks=0, correct=1.0, missing=1.0, fix=1.0, impatient=0.0, idle=0.0)
    seen = run(TeaSession(1, t), 3000)
    notes = [o.note for o in seen]
    for timed in TIMED:
        assert f"{timed} is over" in notes
    fetched = [o for o in seen if "needed-item" in o.cleared]
    assert len(fetched) == len(NEEDS)
    missing = [o.facts["needed-item"] for o in seen if "needed-item" in o.facts]
    assert missing == [" ".join(NEEDS[s]) for s in onto.load().symbols("tea-step") if s in NEEDS]


def test_help_from_the_robot_makes_a_fix_likelier() -> None:
    def errors(hear: str) -> int:
        return sum(
            o.facts.get("task-state") == "error"
            for seed in range(20)
            for o in run(TeaSession(seed), 5000, 3, hear)
        )

    assert errors("instruct") < errors("greet")


# ---- a whole session over a real router ----------------------------------------------------------------
@contextmanager
def simulator(service: Service) -> Iterator[None]:
    """A robot's simulator as `sar up` starts it, in a process group of its own, stopped after."""
    process = subprocess.Popen(
        service.command(sys.executable),
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        yield
    finally:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


@pytest.mark.slow
def test_the_simulated_tea_user_drives_a_session_on_every_robot_over_a_real_router() -> None:
    """Router, planner, decider and simulated user for tea, and every robot's bridge with its simulator:
    the routine reaches the end, every intent is planned with the tea models for every robot, and the
    robots perform them."""
    robots = registry.robots()
    with start_router() as router:
        config = router.client_config(NS, instance="pytest")
        outcomes: list[Outcome] = []
        intents: list[Intent] = []
        states: list[StateUpdate] = []
        scripts: list[ActionScript] = []
        finished: Counter[str] = Counter()
        lock = threading.Lock()

        def on_event(e: ActionEvent | ScriptEvent, _: object) -> None:
            if isinstance(e, ScriptEvent) and e.status == "finished":
                with lock:
                    finished[e.robot] += 1

        with Bus("test", config) as bus:
            bus.subscribe(bus.keys.outcome(), Outcome, lambda m, _: outcomes.append(m))
            bus.subscribe(bus.keys.intent(), Intent, lambda m, _: intents.append(m))
            bus.subscribe(bus.keys.state(ANY), StateUpdate, lambda m, _: states.append(m))
            bus.subscribe(bus.keys.script(ANY), ActionScript, lambda m, _: scripts.append(m))
            bus.subscribe(bus.keys.event(ANY), Event, on_event)
            wait_subscribed(bus)
            own = lambda name: replace(config, instance=name)  # noqa: E731
            with ExitStack() as stack:
                # the robots as `sar up` runs them: each simulator a process of its own, then its bridge
                ports = {e.name: free_port() for e in robots}
                for service in robot_services(Robots(ports=ports, entries=robots)):
                    if not service.announces:
                        stack.enter_context(simulator(service))
                        continue
                    stack.enter_context(
                        ServiceProcess(
                            service.module,
                            service.args,
                            config=own(service.name),
                            ready=f"{service.name}-bridge",
                            timeout=60,  # a vendor's simulator can take a while to start
                        )
                    )
                for service in ("planner", "decider"):
                    module = f"services.{service}"
                    stack.enter_context(
                        run_service(module, "--domain", "tea", config=own(service), ready=service)
                    )
                user = stack.enter_context(
                    run_service(
                        "services.perception",
                        *("--domain", "tea", "--seed", "3", "--rate", "40"),
                        config=own("perception"),
                        ready="perception",
                    )
                )
                done = lambda: any(s.facts.get("task-state") == "done" for s in states)  # noqa: E731
                assert wait_until(done, timeout=120), user.output()
                assert wait_until(lambda: len(outcomes) >= len(intents), timeout=20)
                assert wait_until(lambda: set(finished) == {e.name for e in robots}, timeout=30), finished
    names = {e.name for e in robots}
    assert {s.source for s in states} == {"tea"}
    said = {i.intent for i in intents}
    assert {"follow-script", "confirm", "celebrate"} <= said and said & {
        "instruct",
        "reconcile-belief",
        "inform",
    }
    assert len(outcomes) == len(intents) and {o.intent_id for o in outcomes} == {i.id for i in intents}
    planned = [o for o in outcomes if o.status == "planned"]
    assert len(planned) == len(outcomes), [o for o in outcomes if o.status != "planned"][:3]
    assert all(set(o.scripts) == names for o in planned)
    # planned with the tea models: every Do Turn of a task intent is a tea method
    task_intents = {i.name for i in onto.load().intents if i.category == "task"}
    for s in scripts:
        if s.intent in task_intents:
            assert " by tea-" in s.description, s.description


def test_sar_behave_plans_a_tea_behaviour() -> None:
    done = sar(
        "behave", "reconcile-belief", "--domain", "tea", "--state", "level=4", "needed-item=teabag cupboard"
    )
    assert done.returncode == 0, done.stderr
    said = [a["args"][0] for a in json.loads(done.stdout)["actionList"] if a["name"] == "SayText"]
    assert any("teabag" in s and "cupboard" in s for s in said), said


@pytest.mark.slow
def test_sar_up_runs_the_tea_stack_on_a_secured_bus(tmp_path: Path) -> None:
    """`sar up --domain tea`: the tea user's state (its own source and role), the tea models' behaviours."""
    from tests.test_up import Up

    stack = Up(tmp_path, "--duration", "6", "--domain", "tea", "--stand-in", "--console", "off")
    try:
        tea_state = lambda: any(re.search(r"\sstate\s+tea: ", line) for line in list(stack.lines))  # noqa: E731
        assert wait_until(tea_state, timeout=60), stack.explain()
        greeted = lambda: any('"follow-script by tea-script-' in line for line in list(stack.lines))  # noqa: E731
        assert wait_until(greeted, timeout=30), stack.explain()
        assert stack.process.wait(60) == 0, stack.explain()
        assert "perception exit 0" in stack.stderr()
    finally:
        stack.close()
