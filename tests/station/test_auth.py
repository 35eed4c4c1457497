"""station.auth: the secret stored hashed and never overwritten when damaged, sessions that expire on an injected
clock, the brake on guessing."""
from __future__ import annotations

import doctest
import json
from pathlib import Path

import pytest

import station.auth
from station.auth import (
    LoginThrottle,
    SecretChecker,
    SecretError,
    SessionManager,
    check_secret,
    ensure_secret,
    reset,
    secret_path,
)


def test_doctests() -> None:
    assert doctest.testmod(station.auth).failed == 0


def test_secret_is_stored_hashed_and_private(tmp_path: Path) -> None:
    secret = ensure_secret(tmp_path)
    assert secret is not None
    path = secret_path(tmp_path)
    text = path.read_text()
    assert secret not in text and secret.replace("-", "") not in text
    record = json.loads(text)
    assert record["algorithm"] == "scrypt" and len(bytes.fromhex(record["salt"])) == 16
    assert path.stat().st_mode & 0o077 == 0
    # What a person types: case, spaces and dashes do not matter; anything else is wrong.
    assert check_secret(tmp_path, secret.upper().replace("-", " "))
    assert not check_secret(tmp_path, secret[:-1] + ("a" if secret[-1] != "a" else "b"))
    assert not check_secret(tmp_path, "")


def test_a_damaged_secret_file_is_named_with_the_fix_and_left_alone(tmp_path: Path) -> None:
    ensure_secret(tmp_path)
    path = secret_path(tmp_path)
    for damage in ("{not json", json.dumps({"schema": 1, "algorithm": "scrypt", "n": 3, "r": 8, "p": 1,
                                            "salt": "00" * 16, "hash": "00" * 32}), "[]"):
        path.write_text(damage)
        with pytest.raises(SecretError) as refused:
            ensure_secret(tmp_path)
        assert str(path) in str(refused.value)
        assert f"python -m station reset-secret --data-dir {tmp_path}" in str(refused.value)
        assert path.read_text() == damage            # never silently overwritten


def test_reset_makes_a_new_secret_and_the_old_one_stops_working(tmp_path: Path) -> None:
    old = ensure_secret(tmp_path)
    assert old is not None
    checker = SecretChecker(tmp_path)
    assert checker.check(old)
    stamp = checker.stamp()
    secret_path(tmp_path).write_text("broken")
    new = reset(tmp_path)                              # also the fix for a damaged file
    assert new != old and checker.stamp() != stamp
    assert checker.check(new) and not checker.check(old)


def test_sessions_expire_idle_and_absolute_and_logout_ends_them() -> None:
    now = [0.0]
    sessions = SessionManager(idle_s=600, absolute_s=3600, clock=lambda: now[0])
    token = sessions.create("Lee", "127.0.0.1").token
    for t in range(0, 3600, 500):                      # used every 500 s: idle never runs out
        now[0] = float(t)
        assert sessions.get(token) is not None
    now[0] = 3601.0                                    # but the absolute lifetime does
    assert sessions.get(token) is None and len(sessions) == 0
    other = sessions.create("Sam", "127.0.0.1").token
    assert sessions.get("made-up") is None and sessions.get(None) is None
    sessions.end(other)
    assert sessions.get(other) is None


def test_sessions_are_bounded() -> None:
    sessions = SessionManager(max_sessions=3)
    tokens = [sessions.create(f"n{i}", "x").token for i in range(5)]
    assert len(sessions) == 3 and sessions.get(tokens[0]) is None and sessions.get(tokens[-1]) is not None


def test_failed_logins_lock_an_address_out_for_a_while() -> None:
    now = [0.0]
    throttle = LoginThrottle(max_failures=3, window_s=60, lockout_s=120, clock=lambda: now[0])
    for _ in range(2):
        throttle.failed("10.0.0.5")
    assert throttle.locked_for_s("10.0.0.5") == 0
    now[0] = 61.0                                      # old failures leave the window
    throttle.failed("10.0.0.5")
    assert throttle.locked_for_s("10.0.0.5") == 0
    throttle.failed("10.0.0.5")
    throttle.failed("10.0.0.5")
    assert throttle.locked_for_s("10.0.0.5") == pytest.approx(120)
    assert throttle.locked_for_s("10.0.0.6") == 0      # per address
    now[0] += 121
    assert throttle.locked_for_s("10.0.0.5") == 0
