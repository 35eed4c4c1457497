"""Who may use the station: one per-installation secret, sessions with a cookie, and a brake on guessing.

The secret is made once with `secrets`, shown once to whoever started the game, and stored only as a salted
scrypt hash in ``<data_dir>/station/secret.json`` (written atomically). ``python -m station reset-secret`` makes a
new one, which is also the fix for a damaged file; a damaged file is never overwritten silently.

>>> import tempfile, pathlib
>>> data_dir = pathlib.Path(tempfile.mkdtemp())
>>> secret = ensure_secret(data_dir)          # first start: created, to be printed once
>>> len(secret), ensure_secret(data_dir)      # later starts: already there
(23, None)
>>> check_secret(data_dir, secret), check_secret(data_dir, "guess")
(True, False)

Sessions on an injected clock:

>>> now = [0.0]
>>> sessions = SessionManager(idle_s=60, absolute_s=300, clock=lambda: now[0])
>>> token = sessions.create("Dr. Lee", "127.0.0.1").token
>>> now[0] = 50; sessions.get(token).name
'Dr. Lee'
>>> now[0] = 200; sessions.get(token) is None   # idle for 150 s > 60 s
True
"""
from __future__ import annotations

import hashlib
import hmac
import json
import secrets
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from durable.atomic import atomic_write_text

SECRET_FILE = Path("station") / "secret.json"
#: Letters and digits nobody confuses on a tablet's keyboard (no 0/o, 1/l/i).
ALPHABET = "abcdefghjkmnpqrstuvwxyz23456789"
GROUPS, GROUP_LENGTH = 4, 5                     # 20 characters: about 99 bits
# scrypt's cost: about 16 MiB and tens of milliseconds per check, paid once per login attempt.
SCRYPT = {"n": 2 ** 14, "r": 8, "p": 1}
SCHEMA = 1

Clock = Callable[[], float]


class SecretError(Exception):
    """The stored secret cannot be used; the message names the file and the fix."""


def secret_path(data_dir: Path) -> Path:
    return Path(data_dir) / SECRET_FILE


def _fix(data_dir: Path) -> str:
    return f"make a new secret with `python -m station reset-secret --data-dir {data_dir}`"


def new_secret() -> str:
    """A fresh secret such as ``k7mpq-x2cvd-9hhta-rnw3e``."""
    return "-".join("".join(secrets.choice(ALPHABET) for _ in range(GROUP_LENGTH)) for _ in range(GROUPS))


def normalise(candidate: str) -> str:
    """What a person typed, as it is hashed: case and spaces do not matter, the dashes are optional."""
    return "".join(ch for ch in candidate.lower() if ch not in " \t\r\n-")


def _hash(candidate: str, salt: bytes, n: int, r: int, p: int) -> bytes:
    return hashlib.scrypt(normalise(candidate).encode("utf-8"), salt=salt, n=n, r=r, p=p, dklen=32,
                          maxmem=128 * r * n * p * 2)


@dataclass(frozen=True)
class SecretRecord:
    """The stored hash of the secret; `check` compares a candidate in constant time."""
    salt: bytes
    digest: bytes
    n: int
    r: int
    p: int

    def check(self, candidate: str) -> bool:
        if not isinstance(candidate, str) or len(candidate) > 200:
            return False
        return hmac.compare_digest(_hash(candidate, self.salt, self.n, self.r, self.p), self.digest)


def _write(data_dir: Path, secret: str) -> None:
    salt = secrets.token_bytes(16)
    record = {"schema": SCHEMA, "algorithm": "scrypt", **SCRYPT, "salt": salt.hex(),
              "hash": _hash(secret, salt, **SCRYPT).hex(),
              "created": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    atomic_write_text(secret_path(data_dir), json.dumps(record, indent=2) + "\n")


def load_secret(data_dir: Path) -> SecretRecord:
    """The stored record; `SecretError` naming the file and the fix when it is missing or damaged."""
    path = secret_path(data_dir)
    try:
        data: Any = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise SecretError(f"{path}: there is no station secret yet; {_fix(data_dir)}") from exc
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise SecretError(f"{path}: the station's secret file is unreadable ({exc.__class__.__name__}); "
                          f"{_fix(data_dir)}") from exc
    try:
        if not isinstance(data, dict) or data.get("schema") != SCHEMA or data.get("algorithm") != "scrypt":
            raise ValueError("not a schema-1 scrypt record")
        n, r, p = (data[k] for k in ("n", "r", "p"))
        if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (n, r, p)) \
                or n & (n - 1) or n > 2 ** 20 or r > 64 or p > 16:
            raise ValueError("bad scrypt cost")
        salt, digest = bytes.fromhex(data["salt"]), bytes.fromhex(data["hash"])
        if len(salt) < 8 or len(digest) != 32:
            raise ValueError("bad salt or hash length")
    except (KeyError, TypeError, ValueError) as exc:
        raise SecretError(f"{path}: the station's secret file is damaged ({exc}); {_fix(data_dir)}") from exc
    return SecretRecord(salt, digest, n, r, p)


def ensure_secret(data_dir: Path) -> str | None:
    """Create the installation's secret if there is none and return it (the caller prints it once); None when
    one exists already. A damaged file raises `SecretError`: it is never replaced without being asked."""
    if secret_path(data_dir).exists():
        load_secret(data_dir)
        return None
    secret = new_secret()
    _write(data_dir, secret)
    return secret


def reset(data_dir: Path) -> str:
    """A new secret replacing the old (or a damaged) one; the old one stops working at the next login."""
    secret = new_secret()
    _write(data_dir, secret)
    return secret


def check_secret(data_dir: Path, candidate: str) -> bool:
    """Whether ``candidate`` is the installation's secret (`SecretError` if the file is damaged)."""
    return load_secret(data_dir).check(candidate)


class SecretChecker:
    """The record read once and read again only when the file changes (a `reset` while the game runs)."""

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = Path(data_dir)
        self._stamp: tuple[int, int] | None = None
        self._record: SecretRecord | None = None

    def stamp(self) -> tuple[int, int] | None:
        """The file's (mtime, size), None when it is missing: it changes when the secret is reset."""
        try:
            stat = secret_path(self.data_dir).stat()
        except OSError:
            return None
        return stat.st_mtime_ns, stat.st_size

    def check(self, candidate: str) -> bool:
        stamp = self.stamp()
        if self._record is None or stamp != self._stamp:
            self._record, self._stamp = load_secret(self.data_dir), stamp
        return self._record.check(candidate)


# -- sessions ----------------------------------------------------------------------------------------------------
COOKIE = "magupta_station"


@dataclass
class Session:
    token: str
    name: str                       # who makes the changes (the profile's history says so)
    remote: str
    created_s: float
    last_s: float


class SessionManager:
    """Random-token sessions in memory: refused after ``idle_s`` without use or ``absolute_s`` after login,
    whichever comes first. At most ``max_sessions`` live; the oldest goes first."""

    def __init__(self, idle_s: float = 3600.0, absolute_s: float = 8 * 3600.0, clock: Clock = time.monotonic,
                 max_sessions: int = 256) -> None:
        if idle_s <= 0 or absolute_s <= 0:
            raise ValueError("sessions: idle_s and absolute_s must be positive seconds")
        self.idle_s, self.absolute_s, self.clock, self.max_sessions = idle_s, absolute_s, clock, max_sessions
        # Keyed by the token's hash: a lookup's timing says nothing about a real token.
        self._sessions: OrderedDict[bytes, Session] = OrderedDict()

    @staticmethod
    def _key(token: str) -> bytes:
        return hashlib.sha256(token.encode("utf-8", "replace")).digest()

    def create(self, name: str, remote: str) -> Session:
        now = self.clock()
        session = Session(secrets.token_urlsafe(32), name, remote, now, now)
        self._sessions[self._key(session.token)] = session
        while len(self._sessions) > self.max_sessions:
            self._sessions.popitem(last=False)
        return session

    def expired(self, session: Session) -> bool:
        now = self.clock()
        return now - session.last_s > self.idle_s or now - session.created_s > self.absolute_s

    def get(self, token: str | None, touch: bool = True) -> Session | None:
        """The live session of ``token`` (marked as used now), or None: unknown, logged out or expired."""
        if not token:
            return None
        key = self._key(token)
        session = self._sessions.get(key)
        if session is None:
            return None
        if self.expired(session):
            del self._sessions[key]
            return None
        if touch:
            session.last_s = self.clock()
        return session

    def end(self, token: str | None) -> None:
        """Log out: the token stops working at once."""
        if token:
            self._sessions.pop(self._key(token), None)

    def clear(self) -> None:
        """End every session (the secret was reset)."""
        self._sessions.clear()

    def __len__(self) -> int:
        return len(self._sessions)


class LoginThrottle:
    """Failed logins per remote address: after ``max_failures`` within ``window_s`` that address is locked out for
    ``lockout_s``. A success clears its count. At most ``max_addresses`` are remembered (the oldest go first)."""

    def __init__(self, max_failures: int = 5, window_s: float = 300.0, lockout_s: float = 300.0,
                 clock: Clock = time.monotonic, max_addresses: int = 4096) -> None:
        self.max_failures, self.window_s, self.lockout_s = max_failures, window_s, lockout_s
        self.clock, self.max_addresses = clock, max_addresses
        self._failures: OrderedDict[str, list[float]] = OrderedDict()
        self._locked_until: dict[str, float] = {}
        self.refused = 0

    def locked_for_s(self, remote: str) -> float:
        """Seconds ``remote`` must still wait before another attempt (0: it may try now)."""
        until = self._locked_until.get(remote)
        if until is None:
            return 0.0
        left = until - self.clock()
        if left <= 0:
            del self._locked_until[remote]
            return 0.0
        return left

    def failed(self, remote: str) -> None:
        now = self.clock()
        times = [t for t in self._failures.pop(remote, []) if now - t <= self.window_s] + [now]
        self._failures[remote] = times
        while len(self._failures) > self.max_addresses:
            self._failures.popitem(last=False)
        if len(times) >= self.max_failures:
            self._locked_until[remote] = now + self.lockout_s
            del self._failures[remote]
            while len(self._locked_until) > self.max_addresses:
                del self._locked_until[next(iter(self._locked_until))]

    def succeeded(self, remote: str) -> None:
        self._failures.pop(remote, None)
