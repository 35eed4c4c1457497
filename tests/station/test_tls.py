"""station.tls: a self-signed certificate made once and reused, served over https on loopback; no TLS off loopback
is refused with the fix."""
from __future__ import annotations

import doctest
import ssl
import urllib.request
from pathlib import Path

import pytest
from cryptography import x509

import station.tls
from station.hub import StationHub
from station.server import StationServer
from station.tls import TlsConfig, ensure_certificate, is_loopback, require_tls, server_context, tls_for


def test_doctests() -> None:
    assert doctest.testmod(station.tls).failed == 0


def test_self_signed_certificate_is_made_once_and_reused(tmp_path: Path) -> None:
    cert, key, fingerprint = ensure_certificate(tmp_path, "127.0.0.1")
    stamp = cert.stat().st_mtime_ns, key.read_bytes()
    assert ensure_certificate(tmp_path, "127.0.0.1") == (cert, key, fingerprint)
    assert (cert.stat().st_mtime_ns, key.read_bytes()) == stamp
    names = x509.load_pem_x509_certificate(cert.read_bytes()).extensions.get_extension_for_class(
        x509.SubjectAlternativeName).value
    assert [str(ip) for ip in names.get_values_for_type(x509.IPAddress)] == ["127.0.0.1"]
    assert key.stat().st_mode & 0o077 == 0
    other = ensure_certificate(tmp_path, "clinic-tablet.local")
    assert other[2] != fingerprint                     # one certificate per address


def test_an_https_request_with_that_certificate_works_on_loopback(tmp_path: Path) -> None:
    server = StationServer(StationHub(), data_dir=tmp_path, tls=TlsConfig())
    server.start()
    try:
        assert server.url.startswith("https://127.0.0.1:") and server.fingerprint
        cert, _, fingerprint = ensure_certificate(tmp_path, "127.0.0.1")
        assert fingerprint == server.fingerprint
        context = ssl.create_default_context(cafile=str(cert))     # trust exactly this certificate
        with urllib.request.urlopen(server.url + "/login", context=context, timeout=30) as response:
            assert response.status == 200 and b"Magupta station" in response.read()
        with pytest.raises(urllib.error.URLError):                  # an ordinary client refuses it
            urllib.request.urlopen(server.url + "/login", context=ssl.create_default_context(), timeout=30)
    finally:
        server.stop()


def test_cookie_is_secure_over_tls(tmp_path: Path) -> None:
    server = StationServer(StationHub(), data_dir=tmp_path, tls=TlsConfig(), login_delay_s=0)
    server.start()
    try:
        cert = server.cert_path
        assert cert is not None
        context = ssl.create_default_context(cafile=str(cert))
        data = f"name=Lee&secret={server.secret_created}".encode()

        class NoRedirect(urllib.request.HTTPRedirectHandler):
            def redirect_request(self, *args: object, **kwargs: object) -> None:
                return None

        opener = urllib.request.build_opener(urllib.request.HTTPSHandler(context=context), NoRedirect)
        with pytest.raises(urllib.error.HTTPError) as answer:
            opener.open(server.url + "/login", data=data, timeout=30)
        assert answer.value.code == 303
        cookie = answer.value.headers["Set-Cookie"]
        assert "Secure" in cookie and "HttpOnly" in cookie and "SameSite=Strict" in cookie
    finally:
        server.stop()


def test_off_loopback_without_tls_is_refused_with_the_fix(tmp_path: Path) -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.20")
    with pytest.raises(ValueError, match="--station-cert"):
        require_tls("192.168.1.20", None)
    with pytest.raises(ValueError, match="needs TLS"):
        StationServer(StationHub(), host="0.0.0.0", data_dir=tmp_path)
    assert tls_for("0.0.0.0", None, None) == TlsConfig()


def test_a_given_pair_is_used_and_a_broken_one_named(tmp_path: Path) -> None:
    cert, key, fingerprint = ensure_certificate(tmp_path / "made", "127.0.0.1")
    context, served, found = server_context(TlsConfig(cert, key), tmp_path, "127.0.0.1")
    assert served == cert and found == fingerprint and isinstance(context, ssl.SSLContext)
    with pytest.raises(ValueError, match="--station-key"):
        TlsConfig(cert, None)
    other_key = ensure_certificate(tmp_path / "other", "127.0.0.1")[1]
    with pytest.raises(ValueError, match="key must match"):
        server_context(TlsConfig(cert, other_key), tmp_path, "127.0.0.1")
    junk = tmp_path / "junk.pem"
    junk.write_text("not a certificate")
    with pytest.raises(ValueError, match=str(junk)):
        server_context(TlsConfig(junk, key), tmp_path, "127.0.0.1")
