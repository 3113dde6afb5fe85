"""Securing the connection to a remote Dask scheduler (``--scheduler`` / ``--security``).

A Dask client sends pickled tasks and takes pickled results back: whoever can reach a
plain ``tcp://`` scheduler can run code on its workers, or join as a worker and send
back what it likes. Over TLS with certificates from one CA, the scheduler, its workers
and mmctl's client each prove who they are (mutual TLS), and the traffic is encrypted.

A **security file** is a small TOML file::

    ca_file = "ca.pem"      # the CA that signed every certificate of the cluster
    cert = "node.pem"       # this client's certificate (PEM)
    key = "node.key"        # its private key (PEM, not encrypted)

Paths are relative to the file. :func:`load_security` maps it onto
``distributed.security.Security(require_encryption=True, tls_ca_file=..., tls_client_cert=...,
tls_client_key=...)``, after checking each file (readable, PEM, the key matches the
certificate). **Which wins**: the file's three paths replace Dask's
``distributed.comm.tls.ca-file`` / ``.client.cert`` / ``.client.key``; the other
``distributed.comm.tls.*`` settings (``ciphers``, ``min-version``, ``max-version``)
still come from Dask's configuration. Without a security file, a ``tls://`` address
uses Dask's configuration alone (its files are checked the same way).

:func:`scheduler_security` is what the CLI calls before any work: it checks the address
and the file together and returns the ``Security`` to connect with (or None: Dask's
defaults) and a warning for a plain ``tcp://`` address that is not a loopback one.
"""
from __future__ import annotations

import ipaddress
import ssl
import tomllib
from pathlib import Path

from ..errors import ParameterError

__all__ = ["SECURITY_KEYS", "load_security", "check_tls_files", "scheduler_security",
           "is_loopback"]

#: security-file key -> ``distributed.security.Security`` field
SECURITY_KEYS = {"ca_file": "tls_ca_file", "cert": "tls_client_cert", "key": "tls_client_key"}
#: the same three in Dask's configuration (used when there is no security file)
DASK_CONFIG_KEYS = {"ca_file": "distributed.comm.tls.ca-file",
                    "cert": "distributed.comm.tls.client.cert",
                    "key": "distributed.comm.tls.client.key"}
#: address schemes that encrypt (and authenticate with certificates)
TLS_SCHEMES = ("tls", "wss")
#: address schemes that send everything in the clear
PLAIN_SCHEMES = ("tcp", "ws")


class SecurityError(ParameterError):
    """A security file, or a certificate or key it names, cannot be used."""


def load_security(path: str | Path):
    """The ``distributed.security.Security`` of a security file (module docstring),
    with ``require_encryption=True``; every failure is one :class:`SecurityError` line
    naming the file, the key and the path."""
    from distributed.security import Security
    p = Path(path)
    if not str(path).strip():
        raise SecurityError("--security: the file name is empty")
    if p.is_dir():
        raise SecurityError(f"--security file {str(p)!r} is a folder, not a .toml file")
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SecurityError(f"--security file {str(p)!r} not found") from None
    except OSError as exc:
        raise SecurityError(f"--security file {str(p)!r} cannot be read: "
                            f"{exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise SecurityError(f"{p}: not UTF-8 text: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SecurityError(f"{p}: invalid TOML: {exc}") from None
    known = ", ".join(SECURITY_KEYS)
    for k in raw:
        if k not in SECURITY_KEYS:
            raise SecurityError(f"{p}: unknown key {k!r} (known: {known})")
    for k in SECURITY_KEYS:
        if k not in raw:
            raise SecurityError(f"{p}: missing key {k!r} (a security file needs {known})")
        v = raw[k]
        if not isinstance(v, str) or not v.strip():
            raise SecurityError(f"{p}: {k} = {v!r}: must be a file path (a non-empty string)")
    files = {k: (p.parent / raw[k]) for k in SECURITY_KEYS}
    check_tls_files(files, {k: f"{k} = {raw[k]!r}" for k in SECURITY_KEYS}, prefix=f"{p}: ")
    return Security(require_encryption=True,
                    **{SECURITY_KEYS[k]: str(f.resolve()) for k, f in files.items()})


def check_tls_files(files: dict, names: dict, prefix: str = "") -> None:
    """Check ``files["ca_file"]``, ``files["cert"]`` and ``files["key"]``: each a
    readable PEM file of the right kind, the CA loadable, the key unencrypted and
    matching the certificate (``files["key"]`` None: the key is in the certificate
    file, as Dask allows). ``names[k]`` is how a message names each (the key as
    written, or the Dask setting), after ``prefix`` (the security file). Raises
    :class:`SecurityError`."""
    def fail(msg: str):
        raise SecurityError(prefix + msg)
    texts, shown_as = {}, {}
    for k in ("ca_file", "cert", "key"):
        if k == "key" and files.get(k) is None:
            texts[k], names = texts["cert"], {**names, "key": names["cert"]}
            shown_as[k] = shown_as["cert"]
            continue
        f = Path(files[k])
        shown = shown_as[k] = f"{names[k]} ({f})" if str(f) not in names[k] else names[k]
        if f.is_dir():
            fail(f"{shown}: is a folder, not a PEM file")
        try:
            texts[k] = f.read_bytes()
        except FileNotFoundError:
            fail(f"{shown}: no such file")
        except OSError as exc:
            fail(f"{shown}: cannot be read: {exc.strerror or exc}")
    for k, marker, what in (("ca_file", b"-----BEGIN CERTIFICATE-----", "a PEM certificate"),
                            ("cert", b"-----BEGIN CERTIFICATE-----", "a PEM certificate"),
                            ("key", b"PRIVATE KEY-----", "a PEM private key")):
        if marker not in texts[k]:
            fail(f"{shown_as[k]}: not {what} (no {marker.decode().strip('-')} block)")
    if b"ENCRYPTED" in texts["key"]:
        fail(f"{names['key']}: the key is encrypted with a passphrase; a Dask client "
             f"needs an unencrypted key (openssl ... -nodes)")
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    try:
        ctx.load_verify_locations(cafile=str(files["ca_file"]))
    except ssl.SSLError as exc:
        fail(f"{names['ca_file']}: not a usable CA certificate ({exc.reason or exc})")

    def no_password():
        fail(f"{names['key']}: the key needs a passphrase")
    try:
        key = files.get("key")
        ctx.load_cert_chain(str(files["cert"]), str(key) if key is not None else None,
                            password=no_password)
    except ssl.SSLError as exc:
        if "KEY_VALUES_MISMATCH" in str(exc):
            fail(f"{names['key']} does not match the certificate {names['cert']} "
                 f"(not its private key)")
        fail(f"{names['cert']} with {names['key']}: cannot be loaded ({exc.reason or exc})")


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback IP literals (127.0.0.0/8, ::1); a host name
    is not resolved."""
    h = host.strip("[]").lower()
    if h == "localhost" or h.endswith(".localhost"):
        return True
    try:
        return ipaddress.ip_address(h).is_loopback
    except ValueError:
        return False


def _scheme_and_host(address: str) -> tuple[str, str | None]:
    import dask
    if "://" in address:
        scheme, loc = address.split("://", 1)
    else:
        scheme, loc = dask.config.get("distributed.comm.default-scheme", "tcp"), address
    try:
        from distributed.comm.addressing import parse_host_port
        host, _ = parse_host_port(loc, 8786)
    except (ValueError, TypeError):
        host = None
    return scheme.lower(), host


def scheduler_security(address: str | None, security_file: str | Path | None):
    """Check ``--scheduler ADDRESS`` and ``--security FILE`` together, before any work.

    Returns ``(security, warning)``: the ``Security`` to connect with (None: Dask's own
    configuration), and a one-line warning (or None) for a plain ``tcp://`` address
    that is not a loopback one. Raises :class:`SecurityError` for ``--security``
    without ``--scheduler`` or with a plain address, a bad security file, or a
    ``tls://`` address with neither a security file nor Dask TLS settings."""
    if address is None:
        if security_file is not None:
            raise SecurityError("--security FILE secures the connection to a remote "
                                "scheduler: give --scheduler tls://HOST:PORT too")
        return None, None
    scheme, host = _scheme_and_host(address)
    if security_file is not None:
        if scheme not in TLS_SCHEMES:
            raise SecurityError(f"--security needs a tls:// scheduler address, got "
                                f"--scheduler {address!r}")
        return load_security(security_file), None
    if scheme in TLS_SCHEMES:
        import dask
        conf = {k: dask.config.get(c, None) for k, c in DASK_CONFIG_KEYS.items()}
        if not conf["ca_file"] or not conf["cert"]:
            raise SecurityError(
                f"--scheduler {address!r} is a TLS address: give --security FILE (ca_file, "
                f"cert, key), or set {DASK_CONFIG_KEYS['ca_file']} and "
                f"{DASK_CONFIG_KEYS['cert']} in Dask's configuration")
        check_tls_files(conf, {k: f"Dask config {DASK_CONFIG_KEYS[k]} = {v!r}"
                               for k, v in conf.items()})
        return None, None
    if scheme in PLAIN_SCHEMES and host is not None and not is_loopback(host):
        return None, (f"--scheduler {address}: a plain {scheme}:// connection is neither "
                      f"encrypted nor authenticated, so anyone who can reach the scheduler "
                      f"can run code on its workers or pose as one; on a shared network use "
                      f"tls://HOST:PORT with --security FILE (docs/campaigns.md)")
    return None, None
