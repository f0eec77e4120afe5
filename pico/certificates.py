"""Certificates for a secure deployment, made with the ``cryptography`` library: a CA, the
router's server certificate and a client certificate per identity; and what is wrong with one.

Keys are ECDSA P-256 (quick to make, and what rustls, Zenoh's TLS, takes); certificates are
X.509 v3 with the extensions a TLS library checks (basic constraints, key usage, extended key
usage, subject alternative names, key identifiers).
"""

from __future__ import annotations

import datetime
import ipaddress
from collections.abc import Sequence
from pathlib import Path

from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

Key = ec.EllipticCurvePrivateKey
Certificate = x509.Certificate
IPAddress = x509.IPAddress
BACKDATE = datetime.timedelta(minutes=5)  # a clock a little behind still takes a new one


def new_key() -> Key:
    return ec.generate_private_key(ec.SECP256R1())


def _name(common: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common)])


def _usage(*, ca: bool) -> x509.KeyUsage:
    return x509.KeyUsage(
        digital_signature=True, content_commitment=False, key_encipherment=False,
        data_encipherment=False, key_agreement=False, key_cert_sign=ca, crl_sign=ca,
        encipher_only=False, decipher_only=False,
    )  # fmt: skip


def _builder(
    subject: str, issuer: x509.Name, public: ec.EllipticCurvePublicKey, now: datetime.datetime,
    days: float,
) -> x509.CertificateBuilder:  # fmt: skip
    return (
        x509.CertificateBuilder()
        .subject_name(_name(subject))
        .issuer_name(issuer)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - BACKDATE)
        .not_valid_after(now + datetime.timedelta(days=days))
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
    )


def make_ca(common: str, now: datetime.datetime, days: float) -> tuple[Key, x509.Certificate]:
    """A self-signed CA that may sign leaf certificates only (path length 0)."""
    key = new_key()
    cert = (
        _builder(common, _name(common), key.public_key(), now, days)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_usage(ca=True), critical=True)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def alternative_name(host: str) -> x509.GeneralName:
    """A host as a subject alternative name: an IP address, or else a DNS name."""
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def issue(
    ca_key: Key,
    ca: x509.Certificate,
    common: str,
    now: datetime.datetime,
    days: float,
    hosts: Sequence[str] = (),
) -> tuple[Key, x509.Certificate]:
    """A leaf certificate signed by ``ca``: a server's for ``hosts`` when given (the names a
    client checks), else a client's, whose common name is the identity the router sees."""
    key = new_key()
    usage = [ExtendedKeyUsageOID.SERVER_AUTH] if hosts else [ExtendedKeyUsageOID.CLIENT_AUTH]
    names = [alternative_name(h) for h in hosts] or [x509.DNSName(common.replace("/", "."))]
    ca_public = ca.public_key()
    assert isinstance(ca_public, ec.EllipticCurvePublicKey)
    cert = (
        _builder(common, ca.subject, key.public_key(), now, days)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_usage(ca=False), critical=True)
        .add_extension(x509.ExtendedKeyUsage(usage), critical=False)
        .add_extension(x509.SubjectAlternativeName(names), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_public), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )
    return key, cert


def key_pem(key: Key) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )


def cert_pem(cert: x509.Certificate) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)


def load_cert(path: Path) -> x509.Certificate:
    """A PEM certificate; ValueError naming the file when it is missing or not one."""
    try:
        return x509.load_pem_x509_certificate(path.read_bytes())
    except OSError as exc:
        raise ValueError(f"{path}: cannot read certificate: {exc.strerror}") from None
    except ValueError:
        raise ValueError(f"{path}: not a PEM certificate") from None


def load_key(path: Path) -> object:
    """A PEM private key without a passphrase; ValueError naming the file."""
    try:
        return serialization.load_pem_private_key(path.read_bytes(), password=None)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read key: {exc.strerror}") from None
    except (ValueError, TypeError):
        raise ValueError(f"{path}: not a PEM private key without a passphrase") from None


def common_name_of(cert: x509.Certificate) -> str | None:
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(names[0].value) if names else None


def hosts_of(cert: x509.Certificate) -> list[str]:
    """The DNS names and IP addresses a certificate is for."""
    try:
        names = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    except x509.ExtensionNotFound:
        return []
    return [str(n.value) for n in names if isinstance(n, x509.DNSName | x509.IPAddress)]


def _public_bytes(key: object) -> bytes | None:
    public = getattr(key, "public_key", None)
    if public is None:
        return None
    value = public() if callable(public) else public
    return bytes(
        value.public_bytes(
            serialization.Encoding.DER, serialization.PublicFormat.SubjectPublicKeyInfo
        )
    )


def certificate_problems(
    cert: x509.Certificate,
    *,
    ca: x509.Certificate,
    key: object | None,
    common: str | None,
    now: datetime.datetime,
    where: str,
) -> list[str]:
    """One line per thing wrong with ``cert`` (named ``where``): expired or not yet valid,
    not issued by ``ca``, not the certificate of ``key``, or another common name than
    ``common``."""
    problems: list[str] = []
    if now > cert.not_valid_after_utc:
        problems.append(f"{where}: expired on {cert.not_valid_after_utc:%Y-%m-%d %H:%M} UTC")
    if now < cert.not_valid_before_utc:
        problems.append(f"{where}: not valid before {cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC")
    try:
        cert.verify_directly_issued_by(ca)
    except (ValueError, TypeError, InvalidSignature):
        problems.append(f"{where}: not issued by the deployment's CA ({common_name_of(ca)})")
    if key is not None and _public_bytes(key) != _public_bytes(cert):
        problems.append(f"{where}: does not match its key (another key's certificate)")
    found = common_name_of(cert)
    if common is not None and found != common:
        problems.append(f"{where}: common name is {found!r}, the identity is {common!r}")
    return problems
