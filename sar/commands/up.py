"""`sar up`: the whole stack on this machine: a Zenoh router in this process and every service as its own
process, a client of that router, with simulated robots and a simulated tangram session; the behaviour
trace live on stdout, what happens to the processes on stderr.

The robots are the registry's (``sar/robots.py``: each bridge package's ``robot.py``): each robot's bridge
runs against its simulator (``<robot>-sim``: ours, or the vendor's own program), each simulator a
supervised process of its own on a free loopback port, so the bridge code is the code that drives a real
robot. ``--<robot> URL`` (``--misty URL``, ``--nao URL``, one per registered robot) points a bridge at a
real robot instead and starts no simulator for it; ``--stand-in`` runs ``services.simrobot`` stand-ins
instead (the shared bridge and runner over a driver with no robot behind it), no simulators. A robot
whose simulator is not installed here is said and left out, bridge and all.

Services start in waves, each once the one before has announced itself on the bus (its liveliness
token), so nothing is published before its consumers listen: the observers (recorder, trace), then the
planner and the robots, then the decider and the reactive layer, then perception. They stop in the reverse order, observers
last, so the trace and the recording see the end. Ctrl-C, SIGTERM or the end of ``--duration`` stop the
stack; ``sar/supervisor.py`` has the restart policy (a dead service is restarted with backoff; one in a
crash loop stops the stack with exit 1).

Each service gets the same ``SAR_*`` environment as under ``compose.yaml`` (tests/test_compose.py holds
the two to one contract): ``BusConfig.env()`` of a client of the router, its name as ``SAR_INSTANCE`` and
its role's Zenoh config as ``SAR_ZENOH_CONFIG`` (:func:`role_of`). Logs go to ``<out>/logs/<service>.log``,
the recording to ``<out>``.

Security is on unless ``--insecure``: the router listens on TLS only, lets in the deployment's role users
only and applies its access control (``shared/security.py``); the deployment is ``--secure DIR``
(``.sar/secure/``), made there on the first run. The router honours the ``SAR_*`` environment as a
service does: ``SAR_ZENOH_LISTEN`` is where it listens (instead of ``--port``), ``SAR_ZENOH_CONFIG`` the
Zenoh file it starts from, ``SAR_ZENOH_CONNECT`` the routers it joins; a value that cannot be used stops
``sar up`` with exit 2 before anything starts.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import shutil
import socket
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Final

from sar import robots as registry
from sar.cli import BAD_INPUT, OK
from sar.supervisor import CLEAN_EXITS, Spec, Supervisor, describe
from shared import logs
from shared.bus import Bus, BusError, Presence, Stop, catch_stop, open_router
from shared.config import BusConfig, ConfigError
from shared.keys import KeyExprError, check_name
from shared.robots import RobotEntry, RobotEntryError

if TYPE_CHECKING:
    from shared.security import Secrets

ROOT: Final = Path(__file__).resolve().parents[2]
CONSOLE_PORT: Final = 8765
DEFAULT_PORT: Final = 7447  # Zenoh's own, so `sar trace` in another terminal finds the stack unasked
SECURE_DIR: Final = Path(".sar") / "secure"  # beside recordings/, git-ignored
START_TIMEOUT: Final = 20.0  # per wave; five Python services importing at once take a while on 2 cores
TICK: Final = 0.1
FAILED: Final = 1  # the stack did not stay up (a crash loop), or a service had to be killed to stop


@dataclass(frozen=True, slots=True)
class Service:
    """A service of the stack: ``python -m module *args``, named ``name`` (its instance and log file)."""

    name: str
    module: str
    args: tuple[str, ...] = ()
    program: str = ""  # a program on PATH run instead of `python -m module` (a vendor's simulator)
    wave: int = 0  # started once every earlier wave is up; stopped in the reverse order
    announces: bool = True  # declares alive/<service>/<name> on the bus once it serves
    observer: bool = False  # watches the bus: started first, stopped last
    trace: bool = False  # its stdout is this command's stdout

    def command(self, python: str) -> tuple[str, ...]:
        """The service's command line, ``python`` being the interpreter's."""
        return (self.program, *self.args) if self.program else (python, "-m", self.module, *self.args)


@dataclass(frozen=True, slots=True)
class Robots:
    """Which robots the bridges drive: a real robot's address by robot name; the others, their simulators."""

    urls: Mapping[str, str] = field(default_factory=dict)  # e.g. {"misty": "http://10.0.0.7"}
    stand_in: bool = False  # services.simrobot (a driver with no robot) instead of robots and simulators
    ports: Mapping[str, int] = field(default_factory=dict)  # where a simulator listens (else its entry's)
    containers: bool = False  # simulators listen on every address; bridges find them by service name
    entries: Sequence[RobotEntry] | None = None  # the robots (None: the registry's)


CONTAINERS: Final = Robots(containers=True)
"""The robots as ``compose.yaml`` runs them."""


def robot_services(robots: Robots) -> list[Service]:
    """The robots' part of the stack: simulators (wave 0, they do not join the bus) and bridges (wave 1)."""
    entries = registry.robots() if robots.entries is None else robots.entries
    if robots.stand_in:
        return [Service(e.name, "services.simrobot", ("--robot", e.name), wave=1) for e in entries]
    listen = "0.0.0.0" if robots.containers else "127.0.0.1"  # noqa: S104 - a container's own network
    simulators: list[Service] = []
    bridges: list[Service] = []
    for entry in entries:
        url = robots.urls.get(entry.name)
        if url is None:
            sim = entry.simulator
            port = robots.ports.get(entry.name, sim.port)
            simulators.append(
                Service(
                    entry.simulator_name,
                    sim.module,
                    sim.args(listen, port),
                    program=sim.program,
                    announces=False,
                )
            )
            url = sim.url(entry.simulator_name if robots.containers else listen, port)
        # The bridges' HTTP script endpoints stay off: the stack's scripts come over the bus, and a fixed
        # port would keep two stacks (or a stack and a bridge started by hand) from sharing a machine.
        args = (entry.url_option, url, "--robot", entry.name, "--http", "off")
        bridges.append(Service(entry.name, entry.bridge, args, wave=1))
    return simulators + bridges


def services(seed: int, out: Path, robots: Robots | None = None, domain: str | None = None) -> list[Service]:
    """The stack ``sar up`` runs (and ``compose.yaml`` runs the same way, with :data:`CONTAINERS`).

    ``domain`` (a task domain of hddl/domains.toml; None: the default, tangram, with the services' own
    defaults) goes to the planner (its models), the decider (its rules) and the simulated user. The
    reactive layer reacts with every robot of the stack."""
    task = ("--domain", domain) if domain else ()
    robots = robots or Robots()
    names = [e.name for e in (registry.robots() if robots.entries is None else robots.entries)]
    return [
        Service("recorder", "services.recorder", ("--out", str(out)), wave=0, observer=True),
        Service("trace", "sar.cli", ("trace",), wave=0, announces=False, observer=True, trace=True),
        Service("planner", "services.planner", task, wave=1),
        *robot_services(robots),
        Service("decider", "services.decider", task, wave=2),
        Service("reactive", "services.reactive", tuple(a for n in names for a in ("--robot", n)), wave=2),
        Service("perception", "services.perception", (*task, "--seed", str(seed), "--repeat"), wave=3),
    ]


def free_port() -> int:
    """A TCP port free on the loopback right now (for a simulator started next)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def role_of(service: Service) -> str | None:
    """The role user a service joins a secured bus as (``shared/security.py``); None: it does not join."""
    if service.module.endswith(".simulator"):
        return None  # a robot simulator speaks its robot's protocol, not Zenoh
    module = service.module.removeprefix("services.")
    if module in ("planner", "decider", "reactive", "console"):
        return module
    if module in ("recorder", "sar.cli"):
        return "observer"
    if module == "perception":
        return f"perception-{_arg(service, '--source', _arg(service, '--domain', 'tangram'))}"
    if service.module in {e.bridge for e in registry.robots()} or module == "simrobot":
        return f"bridge-{_arg(service, '--robot', service.name)}"
    raise ValueError(f"no role for service {service.name} ({service.module})")


def _arg(service: Service, option: str, default: str) -> str:
    args = service.args
    return args[args.index(option) + 1] if option in args[:-1] else default


def child_env(
    config: BusConfig, service: Service, base: Mapping[str, str] | None = None, roles: Path | None = None
) -> dict[str, str]:
    """The environment of a service: ``base`` (default: ours) without its ``SAR_*``, then the bus config;
    with ``roles`` (a folder of role configs), its role's as ``SAR_ZENOH_CONFIG``."""
    base = os.environ if base is None else base
    env = {k: v for k, v in base.items() if not k.startswith("SAR_")}
    # The checkout first on the path, so `python -m` finds the services without an install too.
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    env["PYTHONUNBUFFERED"] = "1"  # the live trace, and logs up to the moment a service dies
    role = role_of(service) if roles is not None else None
    if roles is not None and role is not None:
        config = replace(config, zenoh_config=roles / f"{role}.json5")
    return {**env, **config.env(), "SAR_INSTANCE": service.name}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("up", help="run the whole stack here: router, services, simulated robots, live trace")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds once everything is up")
    p.add_argument("--no-trace", action="store_true", help="do not show the trace")
    p.add_argument(
        "--namespace", type=_name, default="default", help="the <ns> of sar/<ns>/** (default: %(default)s)"
    )
    p.add_argument(
        "--port",
        type=int,
        help=f"the router's port; 0 for any free one (default: {DEFAULT_PORT}, or SAR_ZENOH_LISTEN)",
    )
    p.add_argument(
        "--secure",
        type=Path,
        default=SECURE_DIR,
        metavar="DIR",
        help="the deployment's certificates, users and policy, made there if absent (default: %(default)s)",
    )
    p.add_argument(
        "--insecure",
        action="store_true",
        help="no TLS, no authentication, no access control: anyone who reaches the port drives the robots",
    )
    p.add_argument("--seed", type=int, default=1, help="the simulated session's seed (default: %(default)s)")
    p.add_argument(
        "--domain",
        default=None,
        metavar="NAME",
        help="the task domain of hddl/domains.toml (tangram, tea): the planner's models, the decider's "
        "rules and the simulated user (default: tangram)",
    )
    p.add_argument("--out", type=Path, help="where logs and the recording go (default: recordings/<time>/)")
    p.add_argument(
        "--grace", type=float, default=5.0, metavar="S", help="SIGTERM to SIGKILL (default: %(default)s)"
    )
    for entry in _entries():
        p.add_argument(
            f"--{entry.name}",
            dest=_url_dest(entry),
            metavar="URL",
            help=f"drive the {entry.title} at URL ({entry.url_example}) instead of its simulator",
        )
    p.add_argument(
        "--stand-in", action="store_true", help="stand-in robots (services.simrobot: no robot, no simulator)"
    )
    p.add_argument(
        "--console",
        default=f"127.0.0.1:{CONSOLE_PORT}",
        metavar="HOST:PORT",
        help="serve the console page there, on the loopback (default: %(default)s, or a free port if taken); off: none",
    )
    p.set_defaults(func=run)


def console_service(listen: str) -> Service | None:
    """The console (an observer: it follows every message), on a loopback ``HOST:PORT``; None for off.

    A busy default port becomes a free one. Beyond the loopback the console needs its token, which
    ``sar up`` does not pass on: run ``python -m services.console`` for that.
    """
    if listen == "off":
        return None
    host, _, port = listen.rpartition(":")
    if not port.isdigit() or host.strip("[]") not in ("127.0.0.1", "localhost", "::1"):
        raise ValueError(f"--console {listen!r}: give a loopback HOST:PORT (127.0.0.1:8765) or off")
    if int(port) == 0 or not _free(host.strip("[]"), int(port)):
        port = str(free_port())
    return Service("console", "services.console", ("--listen", f"{host}:{port}"), observer=True)


def _free(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def _name(text: str) -> str:
    try:
        return check_name(text, "namespace")
    except KeyExprError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _entries() -> tuple[RobotEntry, ...]:
    """The registry's robots; none (said once, at ``run``) when the registry is broken."""
    try:
        return registry.robots()
    except RobotEntryError:
        return ()


def _url_dest(entry: RobotEntry) -> str:
    return f"robot_url_{entry.name.replace('-', '_')}"


def run(args: argparse.Namespace) -> int:
    out = (args.out or Path("recordings") / datetime.now(UTC).strftime("%Y%m%d-%H%M%S")).resolve()
    try:
        entries = registry.robots()
    except RobotEntryError as err:
        say(f"cannot start: {err}")
        return BAD_INPUT
    urls = {e.name: url for e in entries if (url := getattr(args, _url_dest(e), None))}
    if args.stand_in and urls:
        flags = " / ".join(f"--{name}" for name in urls)
        say(f"cannot start: --stand-in runs no bridges, so {flags} mean nothing with it")
        return BAD_INPUT
    if args.domain is not None:
        # the behaviour package is the planner's: only a stack given a domain pays for importing it here
        from services.planner.behaviour.models import domain_names

        if args.domain not in domain_names():
            say(f"cannot start: no task domain {args.domain!r} (known: {', '.join(domain_names())})")
            return BAD_INPUT
    ports = {e.name: free_port() for e in entries}
    robots = Robots(urls, args.stand_in, ports, entries=entries)
    stack = [s for s in services(args.seed, out, robots, args.domain) if not (s.trace and args.no_trace)]
    try:
        console = console_service(args.console)
    except ValueError as err:
        say(f"cannot start: {err}")
        return BAD_INPUT
    if console is not None:
        stack.append(console)
        say(f"console on http://{console.args[1]}/")
    stack = _without_missing(stack, entries)
    logs.configure("up", "up", "warning")  # the bus's own warnings only; the stack's story is on stderr
    try:
        base = _router_base()
        listen = _listen(args.port, base, secure=not args.insecure)
        secure, made = (None, False) if args.insecure else _secrets(args.secure, [e.name for e in entries])
        stack_roles = {s.name: role_of(s) for s in stack}
        for role in filter(None, stack_roles.values()):
            if secure is not None:
                secure.role_config(role)  # a deployment without a role this stack needs is told now
    except (ConfigError, ValueError) as err:
        say(f"cannot start: {err}")
        return BAD_INPUT
    with catch_stop() as stop:  # caught before anything starts, so an early Ctrl-C still stops cleanly
        try:
            router = open_router(listen, secure=secure, base=base)
        except BusError as err:
            say(f"cannot start: {err}" + (" (try --port 0 for any free port)" if args.port != 0 else ""))
            return BAD_INPUT
        with router:
            if secure is None:
                guard = "INSECURE: no TLS, authentication or access control"
            else:
                guard = f"TLS, role users and access control from {secure.folder}" + (
                    " (made now)" if made else ""
                )
            say(
                f"router on {', '.join(router.endpoints)} ({guard}), namespace {args.namespace}; logs in {out / 'logs'}"
            )
            if secure is not None:
                joins = ",".join(e for e in router.endpoints)
                say(
                    f"to follow it from another terminal: SAR_ZENOH_CONNECT={joins} "
                    f"SAR_ZENOH_CONFIG={secure.role_config('observer')} sar trace"
                )
            config = router.client_config(
                args.namespace, instance="up", user=None if secure is None else "observer"
            )
            config = replace(config, log_level=base.log_level)
            roles = None if secure is None else secure.folder / "roles"
            return _run_stack(stack, config, out, args, stop, roles)


def _router_base() -> BusConfig:
    """Our ``SAR_*`` environment, read as a service reads it (a bad value: ConfigError), for the router."""
    base = BusConfig.from_env()
    if base.mode not in (None, "router"):
        raise ConfigError(f"SAR_ZENOH_MODE={base.mode}: sar up runs the router itself (unset it, or router)")
    return base


def _listen(port: int | None, base: BusConfig, *, secure: bool) -> list[str]:
    """Where the router listens: ``--port`` on the loopback, or ``SAR_ZENOH_LISTEN``, never both."""
    if base.listen is not None and port is not None:
        raise ConfigError("both --port and SAR_ZENOH_LISTEN say where the router listens: give one")
    if base.listen is not None:
        if not base.listen:
            raise ConfigError("SAR_ZENOH_LISTEN is empty: give the router's endpoints, or unset it")
        plain = [e for e in base.listen if not e.startswith("tls/")]
        if secure and plain:
            raise ConfigError(
                f"SAR_ZENOH_LISTEN={','.join(base.listen)}: with security on the router listens on tls/ "
                "endpoints only (or run with --insecure)"
            )
        return list(base.listen)
    if port is not None and not 0 <= port <= 65535:
        raise ConfigError(f"--port {port}: not a TCP port (0-65535)")
    return [f"{'tls' if secure else 'tcp'}/127.0.0.1:{DEFAULT_PORT if port is None else port}"]


def _secrets(folder: Path, robots: Sequence[str]) -> tuple[Secrets, bool]:
    from shared import security  # only a secured stack needs it (and the cryptography it loads)

    return security.load_or_create(folder, robots)


def _run_stack(
    stack: list[Service],
    config: BusConfig,
    out: Path,
    args: argparse.Namespace,
    stop: Stop,
    roles: Path | None = None,
) -> int:
    specs = [_spec(s, config, out, roles) for s in stack]
    supervisor = Supervisor(specs, report=say, grace=args.grace)
    with Bus("up", config) as bus:
        alive = _watch(bus)
        try:
            if _start_waves(stack, supervisor, alive, stop):
                say(
                    "stack up"
                    + (f" for {args.duration:g} s" if args.duration is not None else "; Ctrl-C stops it")
                )
                _supervise(supervisor, stop, args.duration)
        finally:
            codes = _stop_waves(stack, supervisor)
    say("stopped: " + ", ".join(f"{name} {describe(code)}" for name, code in codes.items()))
    if supervisor.failed is not None:
        return FAILED
    return OK if all(code in CLEAN_EXITS for code in codes.values()) else FAILED


def _spec(service: Service, config: BusConfig, out: Path, roles: Path | None = None) -> Spec:
    log = out / "logs" / f"{service.name}.log"
    return Spec(
        name=service.name,
        argv=service.command(sys.executable),
        env=child_env(config, service, roles=roles),
        stdout=None if service.trace else log,
        stderr=log,
    )


class _Alive:
    """The instances present on the bus, as the presence watch reports them."""

    def __init__(self) -> None:
        self.instances: set[str] = set()


def _watch(bus: Bus) -> _Alive:
    alive = _Alive()

    def on_change(presence: Presence) -> None:
        if presence.alive and presence.instance not in alive.instances:
            alive.instances.add(presence.instance)
            say(f"{presence.instance} is up ({presence.service})")
        elif not presence.alive and presence.instance in alive.instances:
            alive.instances.discard(presence.instance)
            say(f"{presence.instance} left the bus")

    bus.watch(on_change)
    return alive


def _start_waves(stack: list[Service], supervisor: Supervisor, alive: _Alive, stop: Stop) -> bool:
    """Start each wave once the one before is up; False when a stop came first."""
    for wave in sorted({s.wave for s in stack}):
        members = [s for s in stack if s.wave == wave]
        supervisor.start([s.name for s in members])
        awaited = {s.name for s in members if s.announces}
        if not _wait(lambda awaited=awaited: awaited <= alive.instances, supervisor, stop, START_TIMEOUT):
            if stop.signal is not None or supervisor.failed is not None:
                return False
            missing = ", ".join(sorted(awaited - alive.instances))
            say(f"{missing} not up after {START_TIMEOUT:.0f} s; starting the rest anyway")
    return True


def _supervise(supervisor: Supervisor, stop: Stop, duration: float | None) -> None:
    """Watch the children until a signal, the end of ``duration``, or a child given up on."""
    deadline = None if duration is None else time.monotonic() + duration
    _wait(lambda: deadline is not None and time.monotonic() >= deadline, supervisor, stop, None)
    if stop.signal is not None:
        say(f"{stop.signal.name}: stopping")
    elif supervisor.failed is None:
        say("duration reached: stopping")


def _wait(done: Callable[[], bool], supervisor: Supervisor, stop: Stop, timeout: float | None) -> bool:
    """Poll the children until ``done()``; False on a signal, a child given up on, or the timeout."""
    deadline = None if timeout is None else time.monotonic() + timeout
    while not done():
        if stop.signal is not None or not supervisor.poll():
            return False
        if deadline is not None and time.monotonic() >= deadline:
            return False
        time.sleep(TICK)
    return True


def _stop_waves(stack: list[Service], supervisor: Supervisor) -> dict[str, int]:
    """Stop the producers first and the observers last, so the trace and the recording see the end."""
    order = sorted({(s.observer, -s.wave) for s in stack})
    codes: dict[str, int] = {}
    for observer, wave in order:
        codes |= supervisor.stop([s.name for s in stack if (s.observer, -s.wave) == (observer, wave)])
    return codes


def _without_missing(stack: list[Service], entries: Sequence[RobotEntry]) -> list[Service]:
    """``stack`` without the services whose code is not here, each said; a robot whose simulator is
    missing goes with its bridge (it would have nothing to drive). The stack runs the rest."""
    missing = {s.name for s in stack if not _installed(s)}
    for entry in entries:
        if entry.simulator_name in missing and entry.name not in missing:
            say(f"{entry.name}: its simulator is not here; running without {entry.title}")
            missing.add(entry.name)
    return [s for s in stack if s.name not in missing]


def _installed(service: Service) -> bool:
    """Whether the service's code is here; a missing one is said."""
    if service.program:
        found = shutil.which(service.program) is not None
        what = service.program
    else:
        what = "sar.commands.trace" if service.trace else service.module
        found = _runnable(what)
    if not found:
        say(f"{service.name}: {what} is not installed here; running without it")
    return found


def _runnable(module: str) -> bool:
    """Whether ``python -m module`` can run: the module exists, and a package has its ``__main__``."""
    try:
        spec = importlib.util.find_spec(module)
        if spec is not None and spec.submodule_search_locations is not None:
            spec = importlib.util.find_spec(f"{module}.__main__")
    except ModuleNotFoundError:
        return False
    return spec is not None


def say(text: str) -> None:
    """One line about the stack, on stderr (stdout is the trace's)."""
    print(f"sar up: {text}", file=sys.stderr, flush=True)
