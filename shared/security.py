"""A deployment's security: certificates, per-role users and passwords, and the router's access control.

``create(folder)`` makes everything a new deployment needs (``sar secure init``, or ``sar up`` on its first
run); ``load(folder)`` reads it back and checks it is whole. What a folder holds:

| file | what | mode |
|---|---|---|
| `ca.pem` | the deployment's own certificate authority (its key is not kept: nothing more is ever signed) | 0644 |
| `router.pem`, `router.key` | the router's TLS certificate (for each `hosts` name) and its key | 0644, 0600 |
| `users.txt` | the router's usrpwd dictionary: a `user:password` line per role user | 0600 |
| `acl.json5` | the router's `access_control` section: deny by default, each role its keys (see ``policy``) | 0644 |
| `router.json5` | a complete zenohd config using the files above (for a router run apart) | 0644 |
| `roles/<user>.json5` | a client's Zenoh config: its user and password, and the CA to check the router with | 0600 |
| `http-token` | the token the bridges' HTTP endpoints ask for when exposed (``SAR_HTTP_TOKEN``) | 0600 |
| `deployment.json` | the robots, perception sources and host names it was made for | 0644 |

Every service is a Zenoh client of the one router, so the router's TLS, authentication and access control
cover the whole stack (Zenoh's manual, "Access Control": rules of messages × flows × key expressions,
subjects by username, policies joining them; ingress is what a client sends to the router, egress what
the router sends on to it). The roles, each a username (``users``):

- ``planner``: reads state and intents; the only one to publish scripts (``robot/*/script``) and outcomes,
  and to answer ``planner/plan``, ``planner/reload`` and ``state``.
- ``bridge-<robot>``: its robot's scripts and cancels in, its robot's events out, answers its robot's
  ``capabilities``. It may also put scripts and cancels on its own robot's keys: its HTTP endpoint sends
  what it takes through the bus so that it is recorded like the rest.
- ``perception-<source>``: writes ``state/<source>`` and ``percept/<source>`` only; hears the scripts (a
  simulated user reacts).
- ``decider``: reads state, publishes intents.
- ``reactive``: reads percepts, publishes reactive actions (``robot/*/reactive``); a bridge takes its
  robot's and publishes what became of them (``robot/<robot>/reactive-event``).
- ``observer``: reads everything and who is present (recorder, ``sar trace``, ``sar up``); writes nothing
  but its own errors.
- ``console``: an observer that also publishes intents and cancels and asks ``planner/plan``, ``state``
  and capabilities (a wizard-of-oz console).
- ``operator``: a console that may also ask ``planner/reload``.

Everything else is denied, the admin space (``@/**``) included: no rule names it, and the router runs
with its admin space off.
"""

from __future__ import annotations

import base64
import datetime
import ipaddress
import json
import os
import re
import secrets
from collections.abc import Iterable, Sequence
from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from shared.config import ConfigError
from shared.keys import KeyExprError, check_name

DEFAULT_SOURCES: Final = ("tangram", "tea")  # the simulated users of the task domains (hddl/domains.toml)
DEFAULT_HOSTS: Final = ("localhost", "127.0.0.1", "router")  # router: compose.yaml's router service
CERT_DAYS: Final = 825  # the longest validity common TLS clients accept for a server certificate
PASSWORD_BYTES: Final = 24
SECRET_MODE: Final = 0o600
PUBLIC_MODE: Final = 0o644
DIR_MODE: Final = 0o700
ANY_NS: Final = "sar/*"  # every namespace: one router, one set of roles, whatever --namespace is used


def bridge_services(robot: str) -> tuple[str, str]:
    """The services a robot's bridge may run as (its ``<robot>-bridge``, or the stand-in ``simrobot``):
    the names it uses in ``error/<service>`` and ``alive/<service>/<instance>``."""
    return (f"{robot}-bridge", "simrobot")


FILES: Final = {
    "ca": "ca.pem",
    "cert": "router.pem",
    "key": "router.key",
    "users": "users.txt",
    "acl": "acl.json5",
    "router": "router.json5",
    "token": "http-token",
    "deployment": "deployment.json",
}
ROLES_DIR: Final = "roles"
_HOSTNAME = re.compile(
    r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$"
)


class SecurityError(ConfigError):
    """A security folder that cannot be used, or a deployment that cannot be made; names the file."""


# ---- the roles and their policy --------------------------------------------------------------------
def users(robots: Sequence[str], sources: Sequence[str] = DEFAULT_SOURCES) -> list[str]:
    """Every role user of a deployment with these robots and perception sources."""
    return [
        "planner",
        "decider",
        "reactive",
        "observer",
        "console",
        "operator",
        *(f"bridge-{r}" for r in robots),
        *(f"perception-{s}" for s in sources),
    ]


@dataclass(frozen=True, slots=True)
class _Grants:
    """What one role may do, as key expressions under ``sar/<ns>/`` (any namespace)."""

    publish: tuple[str, ...] = ()  # put
    subscribe: tuple[str, ...] = ()  # declare a subscriber and be sent the puts
    serve: tuple[str, ...] = ()  # declare a queryable, be sent the queries, reply
    # wider queries it may be sent: a query for robot/*/capabilities reaches every bridge only if each
    # may be sent that key expression itself (the router checks the query's key, not its own part of it)
    asked: tuple[str, ...] = ()
    ask: tuple[str, ...] = ()  # query and be sent the replies
    announce: tuple[str, ...] = ()  # declare a liveliness token
    watch: tuple[str, ...] = ()  # follow liveliness tokens


_READ_ALL: Final = _Grants(subscribe=("**",), watch=("alive/**",))
_CONSOLE: Final = _Grants(
    publish=("intent", "robot/*/cancel", "error/console"),
    subscribe=("**",),
    ask=("planner/plan", "planner/coverage", "state", "robot/*/capabilities", "info/**"),
    announce=("alive/console/*",),
    watch=("alive/**",),
)


def _grants(user: str) -> _Grants:
    if user == "planner":
        return _Grants(
            publish=("robot/*/script", "outcome", "error/planner"),
            subscribe=("state/*", "intent"),
            serve=("planner/plan", "planner/reload", "planner/coverage", "state"),
            ask=("robot/*/capabilities",),  # the live robots (services/planner/live_robots.py)
            announce=("alive/planner/*",),
            watch=("alive/**",),
        )
    if user == "decider":
        return _Grants(
            publish=("intent", "error/decider"), subscribe=("state/*",), announce=("alive/decider/*",)
        )
    if user == "reactive":
        return _Grants(
            publish=("robot/*/reactive", "error/reactive"),
            subscribe=("percept/*",),
            announce=("alive/reactive/*",),
        )
    if user == "observer":
        return _Grants(
            publish=("error/recorder", "error/trace"),
            subscribe=_READ_ALL.subscribe,
            ask=("info/**",),  # `sar nodes`, `sar doctor`
            announce=("alive/recorder/*", "alive/trace/*"),
            watch=_READ_ALL.watch,
        )
    if user == "console":
        return _CONSOLE
    if user == "operator":
        return _Grants(
            publish=_CONSOLE.publish,
            subscribe=_CONSOLE.subscribe,
            ask=(*_CONSOLE.ask, "planner/reload"),
            announce=(*_CONSOLE.announce, "alive/operator/*"),
            watch=_CONSOLE.watch,
        )
    if user.startswith("bridge-"):
        robot_name = user.removeprefix("bridge-")
        robot = f"robot/{robot_name}"
        return _Grants(
            publish=(
                f"{robot}/event",
                f"{robot}/reactive-event",
                f"{robot}/script",  # its HTTP endpoint's scripts, through the bus to itself
                f"{robot}/cancel",
                *(f"error/{s}" for s in bridge_services(robot_name)),
            ),
            subscribe=(f"{robot}/script", f"{robot}/cancel", f"{robot}/reactive"),
            serve=(f"{robot}/capabilities",),
            asked=("robot/*/capabilities",),
            announce=tuple(f"alive/{s}/*" for s in bridge_services(robot_name)),
        )
    if user.startswith("perception-"):
        source = user.removeprefix("perception-")
        return _Grants(
            publish=(f"state/{source}", f"percept/{source}", "error/perception", f"error/{source}"),
            subscribe=("robot/*/script",),
            announce=("alive/perception/*", f"alive/{source}/*"),
        )
    raise SecurityError(f"no role for user {user!r}")


def policy(robots: Sequence[str], sources: Sequence[str] = DEFAULT_SOURCES) -> dict[str, Any]:
    """The router's ``access_control`` section: deny by default, each role user its grants."""
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for user in users(robots, sources):
        ids = []
        for rule_id, flow, messages, keys in _rules(user, _grants(user)):
            rules.append(
                {
                    "id": rule_id,
                    "permission": "allow",
                    "flows": [flow],
                    "messages": messages,
                    "key_exprs": [f"{ANY_NS}/{k}" for k in keys],
                }
            )
            ids.append(rule_id)
        subjects.append({"id": user, "usernames": [user]})
        policies.append({"id": user, "rules": ids, "subjects": [user]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _rules(user: str, g: _Grants) -> Iterable[tuple[str, str, list[str], tuple[str, ...]]]:
    """(id, flow, messages, keys) for each non-empty grant of ``user``."""
    # Every service that announces itself answers who it is on info/<service>/<instance> (shared/bus.py).
    serve = (*g.serve, *(f"info/{a.removeprefix('alive/')}" for a in g.announce))
    parts = [
        ("publish", "ingress", ["put"], g.publish),
        # A publisher sends only once it knows of a subscriber, so it must be told of them, and a
        # subscription wider than its keys (a recorder's sar/<ns>/**) is only covered by a rule as wide.
        ("see-subscribers", "egress", ["declare_subscriber"], ("**",) if g.publish else ()),
        ("subscribe", "ingress", ["declare_subscriber"], g.subscribe),
        ("receive", "egress", ["put"], g.subscribe),
        ("serve", "ingress", ["declare_queryable", "reply"], serve),
        ("be-asked", "egress", ["query"], (*serve, *g.asked)),
        ("ask", "ingress", ["query"], g.ask),
        ("see-queryables", "egress", ["declare_queryable"], g.ask),
        ("be-answered", "egress", ["reply"], g.ask),
        ("announce", "ingress", ["liveliness_token"], g.announce),
        ("watch", "ingress", ["declare_liveliness_subscriber", "liveliness_query"], g.watch),
        ("see", "egress", ["liveliness_token", "reply"], g.watch),
    ]
    # Replay (shared/bus.py, zenoh-ext): a publisher of a replayed key keeps a cache others query, a
    # liveliness token and heartbeats under <key>/@adv/pub/; its subscribers ask and watch there. Only a
    # publisher of the key may serve its cache, so nobody else can make up what is replayed.
    # A cache's replies carry the samples' own keys: those flow as replies on the key itself.
    served, asked = _adv(g.publish), _adv(g.subscribe)
    parts += [
        ("replay-answer", "ingress", ["reply"], _replayed(g.publish)),
        ("replay-answered", "egress", ["reply"], _replayed(g.subscribe)),
        ("replay-serve", "ingress", ["put", "declare_queryable", "reply", "liveliness_token"], served),
        (
            "replay-be-asked",
            "egress",
            ["query", "declare_subscriber", "declare_liveliness_subscriber"],
            served,
        ),
        (
            "replay-ask",
            "ingress",
            ["query", "declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
            asked,
        ),
        ("replay-receive", "egress", ["reply", "put", "liveliness_token", "declare_queryable"], asked),
    ]
    for what, flow, messages, keys in parts:
        if keys:
            yield f"{user} {what}", flow, messages, keys


_REPLAYED_KEYS: Final = re.compile(r"^(\*\*|intent|outcome|robot/[^/]+/(script|cancel|event))$")


def _replayed(keys: tuple[str, ...]) -> tuple[str, ...]:
    """Those of ``keys`` that the bus publishes for replay (``shared/bus.py``, ``REPLAYED``)."""
    return tuple(k for k in keys if _REPLAYED_KEYS.match(k))


def _adv(keys: tuple[str, ...]) -> tuple[str, ...]:
    """Where zenoh-ext's advanced publishers of ``keys`` (the replayed ones) keep their cache and tokens."""
    return tuple(f"{k}/@adv/pub/**" for k in _replayed(keys))


# ---- a deployment's folder -------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class Secrets:
    """A deployment's security folder, checked whole (see :func:`load`)."""

    folder: Path
    robots: tuple[str, ...]
    sources: tuple[str, ...]
    hosts: tuple[str, ...]

    def path(self, what: str) -> Path:
        """The file of ``what`` (a key of :data:`FILES`)."""
        return self.folder / FILES[what]

    def role_config(self, user: str) -> Path:
        """The Zenoh client config of role ``user`` (``SAR_ZENOH_CONFIG`` for a service of that role)."""
        if user not in self.users:
            raise SecurityError(
                f"{self.folder}: no role {user!r} (made for robots {', '.join(self.robots)} and sources "
                f"{', '.join(self.sources)}; `sar secure init --force` with the ones you run)"
            )
        return self.folder / ROLES_DIR / f"{user}.json5"

    @property
    def users(self) -> list[str]:
        return users(self.robots, self.sources)

    def http_token(self) -> str:
        return self.path("token").read_text().strip()

    def router_settings(self) -> dict[str, Any]:
        """The Zenoh settings a router of this deployment runs with, by config path."""
        return router_settings(
            self.path("cert"),
            self.path("key"),
            self.path("users"),
            json.loads(self.path("acl").read_text()),
        )


def router_settings(cert: Path, key: Path, dictionary: Path, acl: dict[str, Any]) -> dict[str, Any]:
    """TLS with this certificate, usrpwd with this dictionary, this access control, no admin space."""
    return {
        "transport/link/tls": {"listen_certificate": str(cert), "listen_private_key": str(key)},
        "transport/auth/usrpwd": {"dictionary_file": str(dictionary)},
        "access_control": acl,
        "adminspace": {"enabled": False},
    }


def zenohd_config(
    listen: Sequence[str], cert: Path, key: Path, dictionary: Path, acl: dict[str, Any]
) -> dict[str, Any]:
    """A whole router config (zenohd's ``-c`` file): these endpoints, no multicast, the secured settings."""
    tree: dict[str, Any] = {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "scouting": {"multicast": {"enabled": False}},
    }
    for path, value in router_settings(cert, key, dictionary, acl).items():
        _nest(tree, path, value)
    return tree


def create(
    folder: Path,
    *,
    robots: Sequence[str],
    sources: Sequence[str] = DEFAULT_SOURCES,
    hosts: Sequence[str] = DEFAULT_HOSTS,
    force: bool = False,
) -> Secrets:
    """Make a new deployment's certificates, users, passwords and policy in ``folder``; secrets 0600.

    An existing deployment there is an error unless ``force`` (which makes every secret anew).
    """
    robots, sources, hosts = _names(robots, "robot"), _names(sources, "source"), _hosts(hosts)
    folder = Path(folder)
    if (folder / FILES["deployment"]).exists() and not force:
        raise SecurityError(f"{folder}: a deployment is already there (--force makes a new one)")
    try:
        folder.mkdir(mode=DIR_MODE, parents=True, exist_ok=True)
        folder.chmod(DIR_MODE)
        (folder / ROLES_DIR).mkdir(mode=DIR_MODE, exist_ok=True)
        (folder / ROLES_DIR).chmod(DIR_MODE)
    except OSError as err:
        raise SecurityError(f"cannot make {folder}: {err.strerror}") from None
    ca_pem, cert_pem, key_pem = _certificates(hosts)
    passwords = {user: secrets.token_urlsafe(PASSWORD_BYTES) for user in users(robots, sources)}
    acl = policy(robots, sources)
    out = Secrets(folder, robots, sources, hosts)
    _write(out.path("ca"), ca_pem, PUBLIC_MODE)
    _write(out.path("cert"), cert_pem, PUBLIC_MODE)
    _write(out.path("key"), key_pem, SECRET_MODE)
    _write(out.path("users"), "".join(f"{u}:{p}\n" for u, p in passwords.items()).encode(), SECRET_MODE)
    _write(out.path("acl"), _json(acl), PUBLIC_MODE)
    router = zenohd_config(
        [f"tls/{_listen_host(hosts)}:7447"], out.path("cert"), out.path("key"), out.path("users"), acl
    )
    _write(out.path("router"), _json(router), PUBLIC_MODE)
    ca64 = base64.b64encode(ca_pem).decode()
    for user, password in passwords.items():
        _write(out.role_config(user), _json(client_settings(user, password, ca64)), SECRET_MODE)
    _write(out.path("token"), (secrets.token_urlsafe(PASSWORD_BYTES) + "\n").encode(), SECRET_MODE)
    manifest = {"robots": list(robots), "sources": list(sources), "hosts": list(hosts)}
    _write(out.path("deployment"), _json(manifest), PUBLIC_MODE)
    return out


def client_settings(user: str, password: str, ca_base64: str) -> dict[str, Any]:
    """A client's Zenoh config: who it is, and the CA it checks the router's certificate with (inline,
    so the file works wherever it is mounted)."""
    return {
        "transport": {
            "auth": {"usrpwd": {"user": user, "password": password}},
            "link": {"tls": {"root_ca_certificate_base64": ca_base64}},
        }
    }


def load(folder: Path) -> Secrets:
    """The deployment in ``folder``, every file checked present, secrets not readable by others."""
    folder = Path(folder)
    manifest_path = folder / FILES["deployment"]
    try:
        manifest = json.loads(manifest_path.read_text())
        found = Secrets(
            folder,
            _names(manifest["robots"], "robot"),
            _names(manifest["sources"], "source"),
            _hosts(manifest["hosts"]),
        )
    except FileNotFoundError:
        raise SecurityError(
            f"{folder}: no deployment here (make one with `sar secure init {folder}`)"
        ) from None
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise SecurityError(f"{manifest_path}: not a deployment manifest ({err})") from None
    needed = [found.path(w) for w in FILES] + [found.role_config(u) for u in found.users]
    for path in needed:
        if not path.is_file():
            raise SecurityError(f"{path}: missing (`sar secure init --force {folder}` makes them all anew)")
    for path in [found.path("key"), found.path("users"), found.path("token")] + [
        found.role_config(u) for u in found.users
    ]:
        if path.stat().st_mode & 0o077:
            raise SecurityError(
                f"{path}: readable by others (mode {path.stat().st_mode & 0o777:o}); chmod 600 it"
            )
    return found


def load_or_create(folder: Path, robots: Sequence[str]) -> tuple[Secrets, bool]:
    """The deployment in ``folder``, made first for ``robots`` if there is none; (it, made now)."""
    if not (Path(folder) / FILES["deployment"]).exists():
        return create(folder, robots=robots), True
    return load(folder), False


# ---- plumbing --------------------------------------------------------------------------------------
def _certificates(hosts: Sequence[str]) -> tuple[bytes, bytes, bytes]:
    """(CA certificate, router certificate for ``hosts``, router key), PEM; the CA's key is dropped."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.UTC)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=CERT_DAYS)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"sar deployment CA {now:%Y-%m-%d}")])
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    key = ec.generate_private_key(ec.SECP256R1())
    names: list[x509.GeneralName] = []
    for host in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, hosts[0])]))
        .issuer_name(ca_name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.SubjectAlternativeName(names), critical=False)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )
    pem = serialization.Encoding.PEM
    key_pem = key.private_bytes(pem, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    return ca.public_bytes(pem), cert.public_bytes(pem), key_pem


def _write(path: Path, data: bytes, mode: int) -> None:
    """Write ``path`` with ``mode`` from its creation on (a secret is never readable by others, even briefly)."""
    try:
        with suppress(FileNotFoundError):
            path.unlink()
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        path.chmod(mode)  # whatever the umask took away from a public file
    except OSError as err:
        raise SecurityError(f"cannot write {path}: {err.strerror}") from None


def _json(value: object) -> bytes:
    return (json.dumps(value, indent=2) + "\n").encode()


def _nest(tree: dict[str, Any], path: str, value: object) -> None:
    *parents, last = path.split("/")
    for part in parents:
        tree = tree.setdefault(part, {})
    tree[last] = value


def _listen_host(hosts: Sequence[str]) -> str:
    """Loopback unless asked for a host beyond the defaults (a router apart, for a lab); compose's
    router has its own config (deploy/zenoh/router.json5)."""
    return "127.0.0.1" if all(h in DEFAULT_HOSTS for h in hosts) else "0.0.0.0"  # noqa: S104


def _names(values: Iterable[str], what: str) -> tuple[str, ...]:
    out = tuple(values)
    if not out and what == "robot":
        raise SecurityError("a deployment needs at least one robot")
    try:
        return tuple(check_name(v, what) for v in out)
    except KeyExprError as err:
        raise SecurityError(str(err)) from None


def _hosts(values: Iterable[str]) -> tuple[str, ...]:
    out = tuple(values)
    if not out:
        raise SecurityError("the router's certificate needs at least one host name")
    for host in out:
        if not (isinstance(host, str) and (_HOSTNAME.match(host) or _is_ip(host))):
            raise SecurityError(f"host {host!r} is not a host name or an IP address")
    return out


def _is_ip(text: str) -> bool:
    try:
        ipaddress.ip_address(text)
    except ValueError:
        return False
    return True
