"""TLS for a station reached over the clinic's network: the therapist's certificate, or a self-signed one made on
first use (its SHA-256 fingerprint printed, to compare with what the tablet's browser shows) and reused afterwards.
Loopback needs none; any other address without TLS is refused.

>>> import tempfile, pathlib
>>> data_dir = pathlib.Path(tempfile.mkdtemp())
>>> cert, key, fingerprint = ensure_certificate(data_dir, "192.168.1.20")
>>> ensure_certificate(data_dir, "192.168.1.20")[2] == fingerprint     # the same certificate, reused
True
>>> len(fingerprint.split(":"))
32
>>> tls_for("127.0.0.1", None, None) is None, tls_for("192.168.1.20", None, None)
(True, TlsConfig(cert_path=None, key_path=None))
"""
from __future__ import annotations

import datetime
import ipaddress
import re
import socket
import ssl
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

from durable.atomic import atomic_write_text

TLS_DIR = Path("station") / "tls"
VALID_DAYS = 825
RENEW_BEFORE_DAYS = 7


@dataclass(frozen=True)
class TlsConfig:
    """The certificate and key to serve with; both None: a self-signed certificate under the data folder."""
    cert_path: Path | None = None
    key_path: Path | None = None

    def __post_init__(self) -> None:
        if (self.cert_path is None) != (self.key_path is None):
            missing = "--station-key" if self.key_path is None else "--station-cert"
            raise ValueError(f"station TLS: a certificate needs its key and a key its certificate; add {missing}")


def is_loopback(host: str) -> bool:
    """Whether ``host`` is reachable from this machine only (127.0.0.0/8, ::1, localhost)."""
    if host.lower() in ("localhost", "localhost."):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def tls_for(host: str, cert: Path | None, key: Path | None) -> TlsConfig | None:
    """What the command line's ``--station HOST``, ``--station-cert`` and ``--station-key`` ask for: the given pair;
    else nothing on loopback and a self-signed certificate on any other address."""
    if cert is not None or key is not None:
        return TlsConfig(Path(cert) if cert else None, Path(key) if key else None)
    return None if is_loopback(host) else TlsConfig()


def require_tls(host: str, tls: TlsConfig | None) -> None:
    """`ValueError` with the fix when ``host`` is not loopback and there is no TLS."""
    if tls is None and not is_loopback(host):
        raise ValueError(f"station: {host} is reachable from the network, so it needs TLS: pass --station-cert "
                         "CERT.pem --station-key KEY.pem, or construct StationServer with tls=TlsConfig() for a "
                         "self-signed certificate (main.py does that for a non-loopback --station); or serve on "
                         "127.0.0.1")


def fingerprint_sha256(cert_pem: bytes) -> str:
    """The certificate's SHA-256 fingerprint as browsers show it: ``AB:CD:...`` (32 pairs)."""
    digest = x509.load_pem_x509_certificate(cert_pem).fingerprint(hashes.SHA256())
    return ":".join(f"{b:02X}" for b in digest)


def _names(host: str) -> list[x509.GeneralName]:
    """The subject alternative names for ``host``; a wildcard bind (0.0.0.0, ::) gets this machine's names."""
    hosts = [host]
    if host in ("0.0.0.0", "::", ""):
        hosts = [socket.gethostname(), "localhost", "127.0.0.1"]
        try:
            hosts += sorted({str(info[4][0]) for info in socket.getaddrinfo(socket.gethostname(), None)})
        except OSError:
            pass
    names: list[x509.GeneralName] = []
    for name in dict.fromkeys(hosts):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(name.strip("[]"))))
        except ValueError:
            names.append(x509.DNSName(name))
    return names


def _usable(cert_pem: bytes, now: datetime.datetime) -> bool:
    cert = x509.load_pem_x509_certificate(cert_pem)
    return cert.not_valid_after_utc - now > datetime.timedelta(days=RENEW_BEFORE_DAYS)


def ensure_certificate(data_dir: Path, host: str) -> tuple[Path, Path, str]:
    """(certificate, key, SHA-256 fingerprint) of this installation's self-signed certificate for ``host``:
    made on first use (an EC P-256 key, the host as its subject alternative name), the same one afterwards until it
    nears expiry. One pair per host, so a tablet that trusted one address keeps trusting it."""
    folder = Path(data_dir) / TLS_DIR
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", host or "any")
    cert_path, key_path = folder / f"{safe}.cert.pem", folder / f"{safe}.key.pem"
    now = datetime.datetime.now(datetime.timezone.utc)
    if cert_path.exists() and key_path.exists():
        cert_pem = cert_path.read_bytes()
        try:
            if _usable(cert_pem, now):
                return cert_path, key_path, fingerprint_sha256(cert_pem)
        except ValueError:
            pass                        # unreadable: a new one below (a certificate holds no patient data)
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"Magupta station {host}"[:64]),
                         x509.NameAttribute(NameOID.ORGANIZATION_NAME, "Magupta (self-signed)")])
    cert = (x509.CertificateBuilder().subject_name(subject).issuer_name(subject).public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=VALID_DAYS))
            .add_extension(x509.SubjectAlternativeName(_names(host)), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.ExtendedKeyUsage([x509.oid.ExtendedKeyUsageOID.SERVER_AUTH]), critical=False)
            .sign(key, hashes.SHA256()))
    key_pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                serialization.NoEncryption())
    cert_pem = cert.public_bytes(serialization.Encoding.PEM)
    atomic_write_text(key_path, key_pem.decode("ascii"), keep_previous=False)
    atomic_write_text(cert_path, cert_pem.decode("ascii"), keep_previous=False)
    return cert_path, key_path, fingerprint_sha256(cert_pem)


def server_context(tls: TlsConfig, data_dir: Path, host: str) -> tuple[ssl.SSLContext, Path, str]:
    """An SSL context for the server, the certificate it serves and that certificate's fingerprint. A given pair
    that cannot be loaded is a `ValueError` naming the files."""
    if tls.cert_path is None or tls.key_path is None:
        cert_path, key_path, fingerprint = ensure_certificate(data_dir, host)
    else:
        cert_path, key_path = Path(tls.cert_path), Path(tls.key_path)
        try:
            fingerprint = fingerprint_sha256(cert_path.read_bytes())
        except (OSError, ValueError) as exc:
            raise ValueError(f"station TLS: {cert_path} is not a readable PEM certificate ({exc}); check "
                             "--station-cert") from exc
    context = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    context.minimum_version = ssl.TLSVersion.TLSv1_2
    try:
        context.load_cert_chain(cert_path, key_path)
    except (OSError, ssl.SSLError) as exc:
        raise ValueError(f"station TLS: cannot load {cert_path} with {key_path} ({exc}); check --station-cert "
                         "and --station-key (the key must match the certificate and be unencrypted)") from exc
    return context, cert_path, fingerprint
