"""The planner as a service: the Zenoh edge of the behaviour planner (``python -m services.planner``).

What it does on the bus (keys from ``shared/keys.py``, messages from ``shared/messages.py``):

- ``state/<source>`` (StateUpdate): merged into the :class:`~services.planner.state_store.StateStore`.
  A fact outside the ontology is refused alone (the rest applies) and reported as one ``Error``
  (``bad-state``) on ``error/planner`` naming the source, each descriptor and value, and in the log.
- ``intent`` (Intent): planned against the merged state with the intent's ``conditions`` over it; one
  ActionScript per robot (the intent's, else the robots alive on the bus: ``live_robots.py`` keeps them
  from liveliness and their ``robot/<robot>/capabilities``; ``--robots`` fixes them instead) whose bridge
  is alive, on ``robot/<robot>/script``, carrying the intent id, then exactly one Outcome on ``outcome``
  (``docs/architecture.md``, "Delivery"): ``planned`` (a script id per robot; ``undeliverable`` names
  the robots left out), ``no-behaviour`` (``unmet``: what no method found, or what the state lacks for
  the intent, such as a level not yet reported), ``rejected`` (``reason``: an unknown intent, a
  condition outside the ontology, no robot, a malformed intent, an id answered before),
  ``undeliverable`` (none of its robots has a bridge alive: nothing is published for them) or
  ``overloaded`` (the intent found ``INTENT_QUEUE`` intents waiting: answered at once, not planned).
- A malformed message on ``intent`` gets a rejected Outcome when its id and intent name can be read,
  else an ``Error`` (``malformed``); one on ``state/*`` an ``Error``. Each is logged; serving goes on.
- Queryables: ``planner/plan`` (Intent → its Outcome and ActionScripts, nothing published),
  ``state`` (→ a StateUpdate per source holding the descriptors it last wrote) and ``planner/reload``
  (Models → Models now served, or an Error naming every problem; the old models stay in service),
  ``planner/coverage`` (→ a Coverage of the models served: ``services/planner/coverage.py``, computed
  on the first query for each model).

Each subscription runs on its own bus worker, never on Zenoh's threads. State and intents come on
different subscriptions, so the bus gives no order between them: an intent that must see a given state
carries it in its ``conditions``. A Planner runs one search at a time, so planning (intents and plan
queries) takes a lock; a reload parses and compiles on the reload worker and swaps the planner in with
one assignment, so intents keep being planned with the old models meanwhile.
"""

from __future__ import annotations

import contextlib
import gc
import os
import time
from collections.abc import Callable, Collection, Sequence
from pathlib import Path
from threading import Lock
from typing import Any

import msgspec

from services.planner.behaviour import (
    LEXICON,
    MODELS,
    BadState,
    Behaviour,
    BehaviourError,
    BehaviourPlanner,
    NoBehaviour,
    UnknownIntent,
    load_lexicon,
)
from services.planner.cache import load_domain
from services.planner.errors import HddlError
from services.planner.live_robots import LiveRobots
from services.planner.state_store import StateStore, minimal_state
from services.planner.validate import validate
from shared import logs
from shared.bus import Bus, BusError, Received
from shared.config import BusConfig
from shared.delivery import INTENT_QUEUE, IdJournal, journal_path
from shared.gc_pause import gc_paused
from shared.messages import (
    ActionScript,
    Coverage,
    Error,
    Id,
    Intent,
    IntentCoverage,
    IntentName,
    MessageError,
    Models,
    Name,
    Outcome,
    StateUpdate,
    decode,
)

SERVICE = "planner"
DUPLICATE = "duplicate: an intent with this id was answered already; it is not planned again"
CUT_OFF = (
    "planner restarted while planning this intent: its scripts may or may not have been sent, "
    "so it is not planned again"
)
log = logs.get_logger("planner.service")


# ---- models ----------------------------------------------------------------------------------------
Lexicons = Path | Sequence[Path]  # one lexicon file, or several merged in order


class ModelError(ValueError):
    """Models that cannot be served; ``problems`` names each (file, line and column where known)."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


def load_planner(files: Sequence[Path], lexicon: Lexicons = LEXICON) -> BehaviourPlanner:
    """Parse, validate and compile the domain ``files`` with ``lexicon`` (one file, or several merged in
    order: a task domain's over the shared one); a ModelError names every problem."""
    try:
        domain = load_domain(*files)
    except HddlError as err:
        raise ModelError([str(d) for d in err.diagnostics]) from None
    problems = validate(domain)
    if problems:
        raise ModelError([str(d) for d in problems])
    try:
        planner = BehaviourPlanner(domain, lexicon=load_lexicon(lexicon))
        _warm(planner)
    except Exception as err:  # noqa: BLE001 - whatever a new model breaks, the old one must stay serving
        named = ", ".join(map(str, _lexicon_files(lexicon)))
        problem = f"cannot compile or plan with the models and {named}: {type(err).__name__}: {err}"
        raise ModelError([problem]) from None
    if not planner.intents:
        raise ModelError([f"{', '.join(map(str, files))}: no task for any intent of the ontology"])
    return planner


def _warm(planner: BehaviourPlanner) -> None:
    """Plan each intent once, so the first real intent does not pay for the planner's lazy caches."""
    state = minimal_state(planner.ontology)
    for intent in planner.intents:
        with contextlib.suppress(BehaviourError):
            planner.plan(intent, state)


def within(root: Path, names: Sequence[str]) -> tuple[Path, ...]:
    """``names`` as files under ``root`` (relative ones from it); a ModelError for any outside it.

    A reload request comes from the bus: it must not make the planner read, and quote in its errors,
    files outside its model folder (nor name the folder: a reply shows no host path).
    """
    root = root.resolve()
    paths = tuple((root / name).resolve() for name in names)
    outside = [name for name, path in zip(names, paths, strict=True) if not path.is_relative_to(root)]
    if outside:
        raise ModelError([f"{name}: outside the model folder" for name in outside])
    return paths


def _lexicon_files(lexicon: Lexicons) -> tuple[Path, ...]:
    return (lexicon,) if isinstance(lexicon, Path) else tuple(lexicon)


def _host_paths(model_root: Path, lexicon: Lexicons) -> tuple[tuple[str, str], ...]:
    """What a reply must not show of this host's file system, and what it shows instead: each lexicon by
    its name, the model folder (resolved or as given) as nothing, so files read relative to it."""
    pairs = {}
    for path in _lexicon_files(lexicon):
        pairs.update({str(path.resolve()): path.name, str(path): path.name})
    for root in (model_root.resolve(), model_root.absolute()):
        pairs[str(root) + os.sep] = ""
    return tuple(sorted(pairs.items(), key=lambda pair: -len(pair[0])))  # the longest first


def _relative(shown: str, path: Path) -> str:
    """A served file as a reply names it: relative to the model folder, else (outside it) by its name."""
    return path.name if os.path.isabs(shown) else shown


# ---- reading what a malformed message still tells -----------------------------------------------------
class _Legible(msgspec.Struct):
    """Any JSON object: the fields of a malformed message that may still be read."""

    id: Any = None
    intent: Any = None
    source: Any = None


def _legible(raw: msgspec.Raw | None) -> _Legible:
    if raw is None:
        return _Legible()
    try:
        return decode(raw, _Legible)
    except MessageError:
        return _Legible()


def _checked(value: object, kind: Any) -> str:
    """``value`` if it is a valid ``kind`` (say, an Id), else ''."""
    try:
        return msgspec.convert(value, kind)
    except msgspec.ValidationError:
        return ""


def _given(**fields: object) -> dict[str, object]:
    """The fields that have a value, for a log line without empty ones."""
    return {name: value for name, value in fields.items() if value}


def _named(err: MessageError, expected: str, key: str) -> str:
    """The error as text, naming the type expected (not the raw JSON a payload is first read as)."""
    return str(MessageError(expected, err.path, err.reason, key))


# ---- addressing -------------------------------------------------------------------------------------
def split_by_liveness(
    robots: Sequence[str], live: Collection[str]
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``robots`` as (those alive, those not), each in the order given: a script is published only for
    a robot whose bridge is alive, and the others are named in the outcome as ``undeliverable``."""
    alive = tuple(r for r in robots if r in live)
    return alive, tuple(r for r in robots if r not in live)


# ---- the service -----------------------------------------------------------------------------------
class PlannerService:
    """The planner on ``bus``: call :meth:`start` to subscribe and answer queries, then ``bus.serve()``."""

    def __init__(
        self,
        bus: Bus,
        planner: BehaviourPlanner,
        files: Sequence[Path],
        *,
        lexicon: Lexicons = LEXICON,
        robots: Sequence[str] | None = None,
        model_root: Path | None = None,
    ) -> None:
        self.bus = bus
        self.planner = planner
        self.files = tuple(files)
        self.lexicon = lexicon
        # The robots an intent that names none goes to: those given, else the ones alive on the bus.
        self.fixed_robots = None if robots is None else tuple(robots)
        # Who is alive is always watched: a script goes only to a robot whose bridge is there to take it.
        self.live = LiveRobots(bus)
        self.model_root = model_root or Path(os.path.commonpath([f.resolve().parent for f in self.files]))
        self._host_paths = _host_paths(self.model_root, lexicon)
        self.store = StateStore(planner.ontology)
        self._planning = Lock()
        self._error_key = bus.keys.error(SERVICE)
        self._coverage: tuple[BehaviourPlanner, dict[str, Any]] | None = None
        # Intent ids answered (by the intent worker only), to refuse a copy; kept in a file, so a planner
        # started again is not made to plan twice what is replayed to it (docs/architecture.md, "Restarts").
        self._answered = IdJournal(journal_path(bus.keys.namespace, SERVICE, bus.origin.instance))

    @property
    def robots(self) -> tuple[str, ...]:
        """The robots an intent that names none goes to now."""
        return self.live.names if self.fixed_robots is None else self.fixed_robots

    def start(self) -> None:
        keys = self.bus.keys
        self.live.start()
        self.bus.subscribe(keys.state("*"), msgspec.Raw, self._on_state, on_error=self._on_bad_state)
        self.bus.subscribe(
            keys.intent(),
            msgspec.Raw,
            self._on_intent,
            on_error=self._on_bad_intent,
            on_shed=self._on_shed_intent,
            queue_size=INTENT_QUEUE,
            inline_when_idle=True,  # an intent after a quiet spell is planned without a thread switch
            replay=True,
        )
        self.bus.queryable(keys.plan(), Intent, self._on_plan)
        self.bus.queryable(keys.state_query(), None, self._on_state_query)
        self.bus.queryable(keys.reload(), Models, self._on_reload)
        self.bus.queryable(keys.coverage(), None, self._on_coverage)

    # -- planning --
    def decide(
        self, intent: Intent, send: Callable[[list[ActionScript]], object] | None = None
    ) -> tuple[Outcome, list[ActionScript]]:
        """What becomes of ``intent`` in the current state: its Outcome and, when planned, its scripts;
        ``send`` is given the scripts as soon as they are made, before the outcome (robots start sooner)."""
        robots = tuple(dict.fromkeys(intent.robots or self.robots))
        if not robots:
            return self._rejected(intent, self._no_robot()), []
        robots, gone = split_by_liveness(robots, self.live.names)
        if not robots:
            refusal = self._refusal(intent)  # a malformed intent is rejected, whoever it was for
            if refusal:
                return self._rejected(intent, refusal), []
            reason = f"no bridge is alive for {', '.join(gone)}: nothing was sent"
            return self._outcome(intent, "undeliverable", reason=reason, undeliverable=gone), []
        try:
            # Its conditions are checked by planning itself (the state's facts are read first): a
            # second check of them before it would cost every intent (25 µs of the planner's path).
            behaviour = self._plan(intent)
        except UnknownIntent as err:
            return self._rejected(intent, str(err)), []
        except BadState as err:  # a condition outside the ontology, or something the intent needs missing
            refusal = self._refusal(intent)
            if refusal:
                return self._rejected(intent, refusal), []
            return self._outcome(intent, "no-behaviour", unmet=tuple(err.problems)), []
        except NoBehaviour as err:
            return self._outcome(intent, "no-behaviour", unmet=tuple(err.unmet) or (str(err),)), []
        scripts = self._scripts(intent, behaviour, robots)
        if send is not None:
            send(scripts)
        ids = {s.robot: s.id for s in scripts}
        return self._outcome(intent, "planned", scripts=ids, undeliverable=gone), scripts

    def _no_robot(self) -> str:
        if self.fixed_robots is None:
            return "no robot: the intent names none and no robot is alive on the bus"
        return "no robot: the intent names none and the planner has no default robots"

    def _refusal(self, intent: Intent) -> str:
        """Why ``intent``'s conditions cannot be planned with whatever the model says, or ''."""
        refused = self.store.checker.refused(intent.conditions) if intent.conditions else ()
        return "conditions outside the ontology: " + "; ".join(map(str, refused)) if refused else ""

    def _plan(self, intent: Intent) -> Behaviour:
        conditions = intent.conditions
        state = {**self.store.values, **conditions} if conditions else self.store.values  # no copy if none
        planner = self.planner  # a reload may swap it meanwhile: this intent is planned with one model
        with self._planning, gc_paused():
            return planner.plan(intent.intent, state)

    def _scripts(self, intent: Intent, behaviour: Behaviour, robots: tuple[str, ...]) -> list[ActionScript]:
        # The behaviour's actions and trace are the wire's own structs: every robot's script shares them.
        return [
            ActionScript(
                origin=self.bus.origin,
                intent_id=intent.id,
                robot=robot,
                priority=intent.priority,
                intent=intent.intent,
                description=behaviour.description,
                actionList=behaviour.action_list,
                trace=behaviour.trace,
            )
            for robot in robots
        ]

    def _decided(
        self, intent: Intent, send: Callable[[list[ActionScript]], object] | None = None
    ) -> tuple[Outcome, list[ActionScript]]:
        """:meth:`decide`, with a failure of the planner itself turned into a rejection (one outcome each)."""
        try:
            return self.decide(intent, send)
        except Exception as err:  # noqa: BLE001 - every intent gets its outcome, even on a planner bug
            log.exception("planning failed", intent=intent.intent)
            return self._rejected(intent, self._shown(f"the planner failed: {type(err).__name__}: {err}")), []

    def _outcome(self, intent: Intent, status: str, **fields: Any) -> Outcome:
        return Outcome(
            origin=self.bus.origin, intent_id=intent.id, intent=intent.intent, status=status, **fields
        )

    def _rejected(self, intent: Intent, reason: str) -> Outcome:
        return self._outcome(intent, "rejected", reason=reason)

    # -- intents --
    def _on_intent(self, raw: msgspec.Raw, received: Received) -> None:
        try:
            intent = decode(raw, Intent)
        except MessageError as err:
            self._bad_intent(_named(err, "Intent", received.key), raw, received)
            return
        with logs.bound(intent_id=intent.id):
            self._serve_intent(intent, received)

    def _serve_intent(self, intent: Intent, received: Received) -> None:
        started = time.time_ns()
        sent_ns = 0  # when its scripts were put (0: none)

        def send(scripts: list[ActionScript]) -> None:
            # The scripts first, as soon as they are made: robots start while the outcome is on its way.
            nonlocal sent_ns
            for script in scripts:
                self.bus.publish(self.bus.keys.script(script.robot), script)
            sent_ns = time.time_ns() if scripts else 0

        if intent.id in self._answered.earlier:  # taken before this planner started: replayed to it
            if self._answered.last_word(intent.id) != "taken" or not self._answered.take(intent.id):
                log.info("intent answered before a restart: not planned again", intent=intent.intent)
                return
            # The planner before took it and was killed before its outcome went: say so, once.
            outcome = self._rejected(intent, CUT_OFF)
        elif self._answered.take(intent.id):
            outcome, _ = self._decided(intent, send)
        else:  # a second copy (a sender's retry, a replay): its first is answered, it is not planned again
            outcome = self._rejected(intent, DUPLICATE)
        self.bus.publish(self.bus.keys.outcome(), outcome)
        self._answered.mark("answered", intent.id)
        done = time.time_ns()
        log.info(
            "intent " + outcome.status,
            intent=intent.intent,
            queued_us=max(0, started - received.received_ns) // 1000,  # waiting in the bus worker's queue
            plan_us=(done - started) // 1000,  # decided and published
            **_given(
                script_us=sent_ns and (sent_ns - received.received_ns) // 1000,  # its arrival → scripts put
                scripts=outcome.scripts,
                unmet=outcome.unmet,
                reason=outcome.reason,
            ),
        )

    def _on_shed_intent(self, raw: msgspec.Raw, received: Received) -> None:
        """An intent that found the planning queue full: answered ``overloaded`` at once, not planned."""
        try:
            intent = decode(raw, Intent)
        except MessageError as err:
            self._bad_intent(_named(err, "Intent", received.key), raw, received)
            return
        if intent.id in self._answered.earlier:  # answered before this planner started: replayed to it
            return
        reason = f"overloaded: {INTENT_QUEUE} intents are waiting to be planned; send it again later"
        self.bus.publish(self.bus.keys.outcome(), self._outcome(intent, "overloaded", reason=reason))
        # Answered: not answered again by a restarted planner it is replayed to. Written after the
        # outcome went: a kill between the two leaves it answered twice (overloaded, then planned), where
        # the other order would leave it unanswered (docs/architecture.md, "Restarts").
        self._answered.mark("overloaded", intent.id)
        # (not logged one by one: the bus logs how many were shed, and the outcome names each)

    def _on_bad_intent(self, err: MessageError, received: Received) -> None:
        self._bad_intent(_named(err, "Intent", received.key), None, received)

    def _bad_intent(self, problem: str, raw: msgspec.Raw | None, received: Received) -> None:
        legible = _legible(raw)
        intent_id = _checked(legible.id, Id) or _checked(received.message_id, Id)
        name = _checked(legible.intent, IntentName)
        with logs.bound(intent_id=intent_id or None):
            log.warning("malformed intent", problem=problem, **_given(sender=received.source))
            if intent_id and name:
                outcome = Outcome(
                    origin=self.bus.origin,
                    intent_id=intent_id,
                    intent=name,
                    status="rejected",
                    reason=problem,
                )
                self.bus.publish(self.bus.keys.outcome(), outcome)
            else:
                self._publish_error("malformed", problem, received.key, intent_id)

    # -- state --
    def _on_state(self, raw: msgspec.Raw, received: Received) -> None:
        try:
            update = decode(raw, StateUpdate)
        except MessageError as err:
            self._bad_state(_named(err, "StateUpdate", received.key), raw, received)
            return
        keyed = self.bus.keys.parse(received.key).source
        if update.source != keyed:  # the router lets a source write its own key only: the key is who sent it
            text = (
                f"state on {received.key} claims source {update.source!r}: a source writes its own key only"
            )
            log.warning("state source does not match its key", key=received.key, claimed=update.source)
            self._publish_error("bad-state", text, received.key, update.id)
            return
        refused = self.store.apply(update)
        log.debug("state merged", source=update.source, facts=list(update.facts), cleared=update.cleared)
        if refused:
            for r in refused:
                log.warning(
                    "state fact refused", source=update.source, descriptor=r.descriptor, value=r.value
                )
            text = f"state from {update.source}: refused " + "; ".join(map(str, refused))
            self._publish_error("bad-state", text, received.key, update.id)

    def _on_bad_state(self, err: MessageError, received: Received) -> None:
        self._bad_state(_named(err, "StateUpdate", received.key), None, received)

    def _bad_state(self, problem: str, raw: msgspec.Raw | None, received: Received) -> None:
        legible = _legible(raw)
        source = _checked(legible.source, Name) or self.bus.keys.parse(received.key).source
        log.warning("malformed state update", problem=problem, source=source)
        about = _checked(legible.id, Id) or _checked(received.message_id, Id)
        self._publish_error("malformed", f"state from {source}: {problem}", received.key, about)

    def _shown(self, text: str) -> str:
        """``text`` as a reply may show it: model files relative to the model folder, the lexicon by name."""
        for host, shown in self._host_paths:
            text = text.replace(host, shown)
        return text

    def _publish_error(self, code: str, text: str, key: str, about: str = "") -> Error:
        error = Error(origin=self.bus.origin, error=code, message=self._shown(text), key=key, about=about)
        self.bus.publish(self._error_key, error)
        return error

    # -- queries --
    def _on_plan(self, intent: Intent | None, _: Received) -> list[Outcome | ActionScript]:
        assert intent is not None  # the bus answers a query without an Intent itself
        with logs.bound(intent_id=intent.id):
            outcome, scripts = self._decided(intent)
        return [outcome, *scripts]

    def _on_state_query(self, _: None, __: Received) -> list[StateUpdate]:
        return [
            StateUpdate(
                origin=self.bus.origin,
                source=source,
                time=max(h.time for h in held.values()),
                facts={d: h.value for d, h in held.items()},
            )
            for source, held in self.store.by_source().items()
        ]

    def _on_coverage(self, _: None, __: Received) -> Coverage:
        from services.planner.coverage import coverage  # the census's imports, only when asked

        serving, files = self.planner, self.files
        cached = self._coverage
        if cached is None or cached[0] is not serving:
            # A planner of its own: the census runs many searches, and intents must not wait for it.
            cached = self._coverage = (serving, coverage(load_planner(files, self.lexicon)))
        found = cached[1]
        rows = tuple(msgspec.convert(row, IntentCoverage) for row in found["intents"])
        return Coverage(
            origin=self.bus.origin,
            intents=rows,
            states=found["states"],
            behaviours=found["behaviours"],
            seconds=found["seconds"],
        )

    def _on_reload(self, request: Models | None, received: Received) -> Models | Error:
        assert request is not None
        started = time.perf_counter()
        try:
            files = within(self.model_root, request.files) if request.files else self.files
            planner = load_planner(tuple(f.resolve() for f in files), self.lexicon)
        except ModelError as err:
            log.error("models refused; the old ones stay in service", problems=err.problems)
            return self._publish_error("bad-model", self._shown(str(err)), received.key, request.id)
        self.planner, self.files = planner, files  # one assignment: the next intent plans with the new model
        _freeze_loaded()  # the new models out of the collector's full passes, the old ones let go
        log.info(
            "models reloaded", files=[str(f) for f in files], seconds=round(time.perf_counter() - started, 3)
        )
        shown = tuple(_relative(self._shown(str(f.resolve())), f) for f in files)
        return Models(origin=self.bus.origin, files=shown, intents=tuple(planner.intents))


# ---- the process ------------------------------------------------------------------------------------
def _freeze_loaded() -> None:
    """Keep what is loaded now (the compiled models above all) out of the cyclic collector's full passes.

    A full pass over the planner's models takes about 0.1 s on the busy 2-core test machine, and it
    holds the interpreter while it runs: an intent arriving then waits for it. Frozen objects are never
    collected, so what an earlier freeze kept (the models a reload replaced) is let go first.
    """
    gc.unfreeze()
    gc.collect()
    gc.freeze()


def run(
    files: Sequence[Path] = MODELS,
    *,
    lexicon: Lexicons = LEXICON,
    robots: Sequence[str] | None = None,
    model_root: Path | None = None,
    config: BusConfig | None = None,
) -> int:
    """Load the models, serve until SIGINT or SIGTERM; the exit code (2: bad models, 1: no bus)."""
    config = config or BusConfig.from_env()
    logs.configure(SERVICE, config.instance, config.log_level)
    try:
        planner = load_planner(files, lexicon)
    except ModelError as err:
        log.error("cannot serve these models", files=[str(f) for f in files], problems=err.problems)
        return 2
    try:
        with Bus(SERVICE, config) as bus:
            PlannerService(bus, planner, files, lexicon=lexicon, robots=robots, model_root=model_root).start()
            _freeze_loaded()
            addressed = "the robots alive" if robots is None else list(robots)
            log.info("planner serving", files=[str(f) for f in files], robots=addressed)
            stopped = bus.serve()
    except BusError as err:
        log.error("bus failed", problem=str(err))
        return 1
    log.info("planner stopped", signal=stopped.name)
    return 0
