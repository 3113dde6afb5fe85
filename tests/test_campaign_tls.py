"""Campaigns on a TLS cluster (issue #23), all on 127.0.0.1: certificates made in the
test with the three ``openssl`` commands of docs/campaigns.md, a TLS scheduler with
two worker processes giving the embedded cluster's table, a client and workers without
a certificate of the CA refused, which configuration wins, and bad security input
refused before any work.

Every process here is started by the test and stopped by it (the module fixture's
finally); should the test process be killed, the scheduler ends itself after 15 idle
minutes (long: a loaded machine can take minutes between two of these tests, and an
idle scheduler stops even with clients connected) and the workers 30 s after losing it."""
from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

distributed = pytest.importorskip("distributed")

import dask  # noqa: E402

from mmctl.campaign import Campaign  # noqa: E402
from mmctl.campaign.executor import cluster_client  # noqa: E402
from mmctl.campaign.security import (SecurityError, is_loopback, load_security,  # noqa: E402
                                     scheduler_security)
from mmctl.cli import main  # noqa: E402

DOCS = Path(__file__).resolve().parents[1] / "docs" / "campaigns.md"
SWEEP = """
scenario = "paper"
duration = 0.5
seed = 3
[[axis]]
kind = "grid"
key = "learner.lam"
values = [5.0, 20.0]
[[axis]]
kind = "random"
key = "initial.q"
distribution = "uniform"
low = [1.5, 1.5]
high = [2.5, 2.5]
samples = 2
"""
ONE_RUN = 'scenario = "paper"\nduration = 0.2\n'
VOLATILE = ["wall_time_s", "sim_wall_time_s", "worker"]
#: nothing listens here: a check that let a bad input through would fail to connect
#: instead, with another message
NOWHERE = "tls://127.0.0.1:1"


def _dask_cli() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "dask"]


def _docs_openssl_commands() -> list[list[str]]:
    """The ``openssl`` lines of the docs' "On a shared network" section."""
    text = DOCS.read_text(encoding="utf-8")
    section = text[text.index("## On a shared network"):]
    section = section[:section.index("\n## ", 5)]
    return [shlex.split(line) for line in section.splitlines() if line.startswith("openssl ")]


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    """The docs' CA and node certificate, a stranger's self-signed certificate (another
    CA), a second key, and the security files naming them."""
    if shutil.which("openssl") is None:
        pytest.skip("needs the openssl command")
    d = tmp_path_factory.mktemp("pki")
    cmds = _docs_openssl_commands()
    assert len(cmds) == 3, cmds                    # "three commands", as the docs say
    for cmd in cmds:
        subprocess.run(cmd, cwd=d, check=True, capture_output=True, timeout=60)
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1",
                    "-subj", "/CN=stranger", "-keyout", "stranger.key", "-out", "stranger.pem"],
                   cwd=d, check=True, capture_output=True, timeout=60)
    for name, (cert, key) in {"security": ("node.pem", "node.key"),
                              "stranger": ("stranger.pem", "stranger.key"),
                              "mismatch": ("node.pem", "stranger.key")}.items():
        (d / f"{name}.toml").write_text(f'ca_file = "ca.pem"\ncert = "{cert}"\nkey = "{key}"\n')
    return d


def _tls_args(d: Path, cert: str = "node") -> list[str]:
    return ["--tls-ca-file", str(d / "ca.pem"), "--tls-cert", str(d / f"{cert}.pem"),
            "--tls-key", str(d / f"{cert}.key")]


def _worker(address: str, tls: list[str], death_timeout: int, log=subprocess.DEVNULL):
    return subprocess.Popen(
        _dask_cli() + ["worker", address, "--nthreads", "1", "--no-nanny", "--no-dashboard",
                       "--host", "127.0.0.1", "--death-timeout", str(death_timeout)] + tls,
        stdout=subprocess.DEVNULL, stderr=log, env=dict(os.environ, MPLBACKEND="Agg"))


@pytest.fixture(scope="module")
def tls_cluster(pki, tmp_path_factory):
    """A TLS scheduler and two workers with the node certificate on 127.0.0.1, and two
    intruders started with them: a worker with the stranger's certificate (and the right
    CA), and one speaking plain TCP to the TLS port."""
    from distributed import Client
    d = tmp_path_factory.mktemp("tls-dask")
    sched_file = d / "scheduler.json"
    procs, logs = [], {}
    try:
        procs.append(subprocess.Popen(
            _dask_cli() + ["scheduler", "--protocol", "tls", "--host", "127.0.0.1", "--port", "0",
                           "--no-dashboard", "--scheduler-file", str(sched_file),
                           "--idle-timeout", "900s"] + _tls_args(pki),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            env=dict(os.environ, MPLBACKEND="Agg")))
        deadline = time.time() + 60
        while not sched_file.is_file() and time.time() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tls://127.0.0.1:"), address
        workers = [_worker(address, _tls_args(pki), 30) for _ in range(2)]
        procs += workers
        logs.update({k: open(d / f"{k}.log", "w+b") for k in ("stranger", "plain")})
        intruders = {"stranger": _worker(address, _tls_args(pki, "stranger"), 4, logs["stranger"]),
                     "plain": _worker(address.replace("tls://", "tcp://"), [], 4, logs["plain"])}
        procs += intruders.values()
        with Client(address, security=load_security(pki / "security.toml"), timeout="30s") as c:
            c.wait_for_workers(2, timeout=90)
        yield {"address": address, "workers": workers, "intruders": intruders, "logs": logs,
               "pki": pki}
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()


def write(d: Path, text: str, name: str = "camp.toml") -> Path:
    p = d / name
    p.write_text(textwrap.dedent(text))
    return p


def one_line_error(capsys) -> str:
    """mmctl's one line on stderr (a loaded machine may add distributed's own log
    lines, e.g. "event loop was unresponsive": not mmctl's output)."""
    err = capsys.readouterr().err
    ours = [line for line in err.splitlines() if line.startswith("mmctl ")]
    assert len(ours) == 1 and "Traceback" not in err, err
    return ours[0]


# --------------------------------------------------------------------------- the cluster
def test_tls_campaign_gives_the_embedded_table(tmp_path, tls_cluster, capsys):
    camp_file = write(tmp_path, SWEEP)
    camp = Campaign.load(camp_file)
    assert len(camp) == 4
    out = tmp_path / "tls"
    rc = main(["sweep", str(camp_file), "--scheduler", tls_cluster["address"], "--security",
               str(tls_cluster["pki"] / "security.toml"), "--out", str(out), "--no-plots",
               "--quiet"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "mmctl sweep: warning" not in err, err
    with cluster_client(workers=1) as c:           # the embedded cluster: loopback only
        assert c.scheduler.address.startswith("tcp://127.0.0.1:"), c.scheduler.address
        emb = camp.run(c, out_dir=tmp_path / "emb", progress=False, plots=False)
    got = pd.read_parquet(out / "runs.parquet")
    assert len(got) == 4 and list(got["status"]) == ["ok"] * 4
    pd.testing.assert_frame_equal(got.drop(columns=VOLATILE), emb.drop(columns=VOLATILE),
                                  check_dtype=False)
    pids = {int(w.rsplit(":", 1)[1]) for w in got["worker"]}
    assert pids <= {p.pid for p in tls_cluster["workers"]}   # ran on the TLS workers


def test_client_without_the_certificate_is_refused(tmp_path, tls_cluster, capsys):
    camp_file = write(tmp_path, ONE_RUN)
    addr, pki = tls_cluster["address"], tls_cluster["pki"]
    # a certificate the cluster's CA did not sign
    assert main(["sweep", str(camp_file), "--scheduler", addr, "--security",
                 str(pki / "stranger.toml"), "--out", str(tmp_path / "a"), "--quiet"]) == 2
    err = one_line_error(capsys)
    # (the reason depends on timing: the server's "unknown ca" alert, or an EOF when the
    # client had already sent its part of a TLS 1.3 handshake)
    assert f"the Dask scheduler '{addr}' refused the TLS connection" in err, err
    assert "SSL" in err, err
    # no certificate at all: plain TCP to the TLS port (loopback: no warning)
    plain = addr.replace("tls://", "tcp://")
    assert main(["sweep", str(camp_file), "--scheduler", plain, "--out", str(tmp_path / "b"),
                 "--quiet"]) == 2
    err = one_line_error(capsys)
    assert f"cannot reach the Dask scheduler '{plain}'" in err, err
    # Dask's configuration is honoured without --security (here: the stranger's files,
    # refused), and --security wins over it (the node's files, accepted)
    conf = {"distributed.comm.tls.ca-file": str(pki / "ca.pem"),
            "distributed.comm.tls.client.cert": str(pki / "stranger.pem"),
            "distributed.comm.tls.client.key": str(pki / "stranger.key")}
    with dask.config.set(conf):
        assert main(["sweep", str(camp_file), "--scheduler", addr, "--out",
                     str(tmp_path / "c"), "--quiet"]) == 2
        assert "refused the TLS connection" in one_line_error(capsys)
        rc = main(["sweep", str(camp_file), "--scheduler", addr, "--security",
                   str(pki / "security.toml"), "--out", str(tmp_path / "d"), "--quiet"])
        assert rc == 0, capsys.readouterr().err
    assert list(pd.read_csv(tmp_path / "d" / "runs.csv")["status"]) == ["ok"]


def test_worker_without_the_certificate_cannot_join(tls_cluster):
    from distributed import Client
    intruders, logs = tls_cluster["intruders"], tls_cluster["logs"]
    for name, p in intruders.items():
        rc = p.wait(timeout=60)            # each gives up after its 4 s death timeout
        logs[name].seek(0)
        log = logs[name].read().decode(errors="replace")
        assert rc != 0, (name, log[-2000:])
        assert "Timed out" in log or "failed to start" in log, (name, log[-2000:])
    # the cluster holds exactly the two workers started with the node certificate
    sec = load_security(tls_cluster["pki"] / "security.toml")
    with Client(tls_cluster["address"], security=sec, timeout="30s") as c:
        pids = c.run(os.getpid)
    assert sorted(pids.values()) == sorted(p.pid for p in tls_cluster["workers"])
    assert all(a.startswith("tls://127.0.0.1:") for a in pids)


# --------------------------------------------------------------------------- bad input
def _bad_security(d: Path, pki: Path, name: str, body: str) -> Path:
    p = d / f"{name}.toml"
    p.write_text(body.format(pki=pki))
    return p


@pytest.mark.parametrize("body, expect", [
    ('ca_file = "{pki}/ca.pem"\ncert = "nope.pem"\nkey = "{pki}/node.key"\n',
     r"nope\.toml: cert = 'nope\.pem' \(.*nope\.pem\): no such file"),
    ('ca_file = "{pki}"\ncert = "{pki}/node.pem"\nkey = "{pki}/node.key"\n',
     r"nope\.toml: ca_file = '.*pki\d*'.*: is a folder, not a PEM file"),
    ('ca_file = "{pki}/ca.pem"\ncert = "{pki}/security.toml"\nkey = "{pki}/node.key"\n',
     r"nope\.toml: cert = '.*security\.toml'.*: not a PEM certificate"),
    ('ca_file = "{pki}/ca.pem"\ncert = "{pki}/node.pem"\nkey = "{pki}/stranger.key"\n',
     r"nope\.toml: key = '.*stranger\.key' does not match the certificate cert = '.*node\.pem'"),
    ('ca_file = "{pki}/ca.pem"\ncert = "{pki}/node.pem"\nkey = "{pki}/node.key"\ncertfile = "x"\n',
     r"nope\.toml: unknown key 'certfile' \(known: ca_file, cert, key\)"),
    ('ca_file = "{pki}/ca.pem"\ncert = "{pki}/node.pem"\n',
     r"nope\.toml: missing key 'key'"),
    ('ca_file = "{pki}/ca.pem"\ncert = "{pki}/node.pem"\nkey = 3\n',
     r"nope\.toml: key = 3: must be a file path"),
    ('ca_file = "{pki}/ca.pem\n', r"nope\.toml: invalid TOML"),
])
def test_bad_security_file_one_line_before_any_work(tmp_path, pki, capsys, body, expect):
    sec = _bad_security(tmp_path, pki, "nope", body)
    camp_file = write(tmp_path, ONE_RUN)
    for cmd in (["sweep", str(camp_file)], ["compare", "--strategies", "agitsmc"]):
        out = tmp_path / f"out-{cmd[0]}"
        assert main(cmd + ["--scheduler", NOWHERE, "--security", str(sec), "--out", str(out),
                           "--quiet"]) == 2
        err = one_line_error(capsys)
        assert re.search(expect, err), err
        assert not out.exists()                      # nothing was written: no work began


def test_unreadable_certificate_file(tmp_path, pki, capsys):
    if os.geteuid() == 0:
        pytest.skip("root reads a file of mode 000")
    key = tmp_path / "node.key"
    key.write_bytes((pki / "node.key").read_bytes())
    key.chmod(0)
    sec = _bad_security(tmp_path, pki, "sec",
                        'ca_file = "{pki}/ca.pem"\ncert = "{pki}/node.pem"\nkey = "node.key"\n')
    assert main(["sweep", str(write(tmp_path, ONE_RUN)), "--scheduler", NOWHERE, "--security",
                 str(sec), "--quiet"]) == 2
    assert "sec.toml: key = 'node.key'" in one_line_error(capsys)


def test_security_needs_a_tls_address(tmp_path, pki, capsys):
    camp_file = write(tmp_path, ONE_RUN)
    sec = str(pki / "security.toml")
    assert main(["sweep", str(camp_file), "--scheduler", "tcp://127.0.0.1:1", "--security",
                 sec, "--quiet"]) == 2
    assert "--security needs a tls:// scheduler address, got --scheduler 'tcp://127.0.0.1:1'" \
        in one_line_error(capsys)
    assert main(["sweep", str(camp_file), "--security", sec, "--quiet"]) == 2
    assert "give --scheduler tls://HOST:PORT too" in one_line_error(capsys)
    assert main(["sweep", str(camp_file), "--security", str(tmp_path / "missing.toml"),
                 "--scheduler", NOWHERE, "--quiet"]) == 2
    assert "--security file" in (err := one_line_error(capsys)) and "missing.toml" in err
    # tls:// with neither a security file nor Dask TLS settings
    with dask.config.set({"distributed.comm.tls.ca-file": None,
                          "distributed.comm.tls.client.cert": None}):
        assert main(["sweep", str(camp_file), "--scheduler", NOWHERE, "--quiet"]) == 2
    assert "is a TLS address: give --security FILE" in one_line_error(capsys)
    # Dask's configuration is checked like a security file
    with dask.config.set({"distributed.comm.tls.ca-file": str(pki / "ca.pem"),
                          "distributed.comm.tls.client.cert": str(tmp_path / "gone.pem"),
                          "distributed.comm.tls.client.key": str(pki / "node.key")}):
        assert main(["sweep", str(camp_file), "--scheduler", NOWHERE, "--quiet"]) == 2
    err = one_line_error(capsys)
    assert "Dask config distributed.comm.tls.client.cert = " in err and "no such file" in err


# --------------------------------------------------------------------------- plain tcp
def test_plain_tcp_off_loopback_warns(tmp_path, capsys):
    for host in ("127.0.0.1", "127.3.2.1", "localhost", "[::1]", "::1"):
        assert is_loopback(host), host
    for host in ("10.0.0.5", "192.168.1.20", "0.0.0.0", "lab-node.example.org", "::"):
        assert not is_loopback(host), host
    assert scheduler_security("tcp://127.0.0.1:8786", None) == (None, None)
    assert scheduler_security("localhost:8786", None) == (None, None)
    for addr in ("tcp://10.0.0.5:8786", "10.0.0.5:8786", "tcp://lab-node.example.org:8786"):
        sec, warning = scheduler_security(addr, None)
        assert sec is None and "neither encrypted nor authenticated" in warning
        assert "--security FILE" in warning and "\n" not in warning
    # the CLI prints it as one line and goes on (here to a missing campaign file: exit 2
    # on that, and nothing connects to 10.0.0.5)
    assert main(["sweep", str(tmp_path / "no.toml"), "--scheduler", "tcp://10.0.0.5:8786",
                 "--quiet"]) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("mmctl ")]
    assert len(lines) == 2, lines
    assert lines[0].startswith("mmctl sweep: warning: --scheduler tcp://10.0.0.5:8786: a plain "
                               "tcp:// connection is neither encrypted nor authenticated")
    assert lines[1].startswith("mmctl sweep: error: campaign file")


def test_load_security_maps_onto_dask_security(tmp_path, pki):
    """Relative paths resolve against the file; encryption is required; the file's
    three paths win over Dask's settings, the other TLS settings still apply."""
    sub = tmp_path / "conf"
    sub.mkdir()
    rel = os.path.relpath(pki, sub)
    (sub / "s.toml").write_text(f'ca_file = "{rel}/ca.pem"\ncert = "{rel}/node.pem"\n'
                                f'key = "{rel}/node.key"\n')
    with dask.config.set({"distributed.comm.tls.ca-file": "/elsewhere/ca.pem",
                          "distributed.comm.tls.client.cert": "/elsewhere/c.pem",
                          "distributed.comm.tls.ciphers": "ECDHE-RSA-AES256-GCM-SHA384"}):
        sec = load_security(sub / "s.toml")
    assert sec.require_encryption is True
    assert sec.tls_ca_file == str((pki / "ca.pem").resolve())
    assert sec.tls_client_cert == str((pki / "node.pem").resolve())
    assert sec.tls_client_key == str((pki / "node.key").resolve())
    assert sec.tls_ciphers == "ECDHE-RSA-AES256-GCM-SHA384"
    with pytest.raises(SecurityError, match="unknown key 'ca'"):
        (sub / "t.toml").write_text('ca = "x"\n')
        load_security(sub / "t.toml")
