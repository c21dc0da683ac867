"""Dask over TLS: a tls:// cluster with certificates made here, refused schemes and missing
credentials in one line, and a LocalCluster that serves no HTTP."""
from __future__ import annotations

import datetime
import os

import pytest

from optimizer import campaign, config
from optimizer.config import ConfigError
from optimizer.dask_executor import DaskExecutor
from optimizer.executor import WorkerPool

pytestmark = pytest.mark.dask

DESIGNS = [[15000.0, 15000.0, 105000.0, 2.5e6, 1216.62, 99.99, 170.34],
           [35000.0, 35000.0, 55000.0, 5.5e6, 750.0, 750.0, 750.0],
           [20000.0, 30000.0, 60000.0, 1e6, 900.0, 300.0, 500.0]]


@pytest.fixture(scope="module", autouse=True)
def pure_python_workers():
    # The Dask workers need no compiled kernel to be checked; it keeps their start short.
    saved = os.environ.get("HALFCAR_NUMBA")
    os.environ["HALFCAR_NUMBA"] = "0"
    yield
    if saved is None:
        os.environ.pop("HALFCAR_NUMBA")
    else:
        os.environ["HALFCAR_NUMBA"] = saved


def _certificates(folder) -> dict[str, str]:
    """A CA and one certificate it signs (for the cluster and the client alike), as PEM files."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.timezone.utc)

    def name(text):
        return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, text)])

    def pem_key(key):
        return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                 serialization.NoEncryption())

    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (x509.CertificateBuilder().subject_name(name("test CA")).issuer_name(name("test CA"))
          .public_key(ca_key.public_key()).serial_number(x509.random_serial_number())
          .not_valid_before(now - datetime.timedelta(minutes=5))
          .not_valid_after(now + datetime.timedelta(days=1))
          .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
          .sign(ca_key, hashes.SHA256()))
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (x509.CertificateBuilder().subject_name(name("dask")).issuer_name(ca.subject)
            .public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
            .sign(ca_key, hashes.SHA256()))
    files = {"ca": folder / "ca.pem", "cert": folder / "cert.pem", "key": folder / "key.pem"}
    files["ca"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    files["cert"].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    files["key"].write_bytes(pem_key(key))
    # A second CA that signed nothing of the cluster's: a client trusting it is refused.
    other_key = ec.generate_private_key(ec.SECP256R1())
    other = (x509.CertificateBuilder().subject_name(name("other CA")).issuer_name(name("other CA"))
             .public_key(other_key.public_key()).serial_number(x509.random_serial_number())
             .not_valid_before(now - datetime.timedelta(minutes=5))
             .not_valid_after(now + datetime.timedelta(days=1))
             .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
             .sign(other_key, hashes.SHA256()))
    files["other_ca"] = folder / "other_ca.pem"
    files["other_ca"].write_bytes(other.public_bytes(serialization.Encoding.PEM))
    return {k: str(v) for k, v in files.items()}


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    return _certificates(tmp_path_factory.mktemp("tls"))


@pytest.fixture(scope="module")
def tls_cluster(certs):
    """A tls:// LocalCluster that requires encryption and certificates signed by the CA."""
    from distributed import LocalCluster
    from distributed.security import Security
    sec = Security(tls_ca_file=certs["ca"], tls_scheduler_cert=certs["cert"],
                   tls_scheduler_key=certs["key"], tls_worker_cert=certs["cert"],
                   tls_worker_key=certs["key"], tls_client_cert=certs["cert"],
                   tls_client_key=certs["key"], require_encryption=True)
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                           protocol="tls://", security=sec, dashboard_address=None)
    yield cluster
    cluster.close()


def _spec(fmu_path):
    return campaign.plant_spec(config.paper(), fmu_path)


def test_a_tls_cluster_evaluates_with_the_config_s_certificates(fmu_path, certs, tls_cluster):
    address = tls_cluster.scheduler.address
    assert address.startswith("tls://")
    cfg = config.paper().with_overrides(scheduler=address, tls_ca_file=certs["ca"],
                                        tls_cert=certs["cert"], tls_key=certs["key"])
    tls = (cfg.run.tls_ca_file, cfg.run.tls_cert, cfg.run.tls_key)
    ex = DaskExecutor(_spec(fmu_path), scheduler=address, tls=tls)
    try:
        remote = ex.map(DESIGNS)
    finally:
        ex.close()
    pool = WorkerPool(_spec(fmu_path), 1)
    try:
        local = pool.map(DESIGNS)
    finally:
        pool.close()
    assert [e.metrics for e in remote] == [e.metrics for e in local]
    assert all(e.ok for e in remote)


def test_tls_files_without_a_scheduler_give_a_tls_local_cluster(fmu_path, certs):
    ex = DaskExecutor(_spec(fmu_path), workers=1, tls=(certs["ca"], certs["cert"], certs["key"]))
    try:
        assert ex._cluster.scheduler.address.startswith("tls://")
        assert all(e.ok for e in ex.map(DESIGNS[:1]))
    finally:
        ex.close()


def test_tls_without_credentials_is_one_line(fmu_path, tls_cluster):
    address = tls_cluster.scheduler.address
    with pytest.raises(ConfigError) as info:
        DaskExecutor(_spec(fmu_path), scheduler=address)
    assert str(info.value) == (f"run.scheduler = {address!r} needs TLS credentials: set "
                               f"run.tls_ca_file, run.tls_cert and run.tls_key (or "
                               f"--tls-ca-file, --tls-cert, --tls-key)")


def test_a_client_that_trusts_another_ca_is_refused_in_one_line(fmu_path, certs, tls_cluster):
    address = tls_cluster.scheduler.address
    with pytest.raises(ConfigError) as info:
        DaskExecutor(_spec(fmu_path), scheduler=address, connect_timeout=3,
                     tls=(certs["other_ca"], certs["cert"], certs["key"]))
    assert "\n" not in str(info.value)
    assert str(info.value).startswith(f"run.scheduler = {address!r}: no Dask scheduler "
                                      f"answered over TLS")


def test_an_unreadable_certificate_is_a_config_error(fmu_path, certs, tmp_path):
    bad = tmp_path / "bad.pem"
    bad.write_text("not a certificate\n")
    with pytest.raises(ConfigError, match=r"^run.tls_cert / run.tls_key / run.tls_ca_file "
                                          r"cannot be used: "):
        DaskExecutor(_spec(fmu_path), scheduler="tls://127.0.0.1:1",
                     tls=(certs["ca"], str(bad), certs["key"]))
    with pytest.raises(ConfigError, match=r"^run.tls_key = '/nonexistent.pem' is not a file$"):
        DaskExecutor(_spec(fmu_path), scheduler="tls://127.0.0.1:1",
                     tls=(certs["ca"], certs["cert"], "/nonexistent.pem"))


@pytest.mark.parametrize("overrides,message", [
    ({"scheduler": "tlz://10.0.0.1:8786"},
     "run.scheduler = 'tlz://10.0.0.1:8786': unknown scheme 'tlz://' (one of tcp://, tls://, "
     "ws://, wss://, ucx://; tls:// encrypts)"),
    ({"scheduler": "tcp://10.0.0.1:8786", "tls_ca_file": "/ca.pem", "tls_cert": "/c.pem"},
     "run.scheduler = 'tcp://10.0.0.1:8786' is not encrypted but run.tls_ca_file is set: use "
     "tls://HOST:PORT"),
    ({"scheduler": "tls://10.0.0.1:8786", "tls_cert": "/c.pem"},
     "run.tls_cert is set but run.tls_ca_file is not: TLS needs the CA's certificate and this "
     "client's certificate (and key)"),
])
def test_scheduler_schemes_and_tls_settings_are_checked_up_front(overrides, message):
    with pytest.raises(ConfigError) as info:
        config.paper().with_overrides(**overrides)
    assert str(info.value) == message


def test_the_cli_refuses_a_misspelt_scheme_in_one_line(capsys):
    from optimizer.__main__ import main
    assert main(["--scheduler", "tlz://10.0.0.1:8786", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown scheme 'tlz://'" in err


def test_tls_files_in_a_config_are_relative_to_its_folder(tmp_path):
    text = config.paper_text().replace("[run]\n", "[run]\ntls_ca_file = \"certs/ca.pem\"\n"
                                       "tls_cert = \"certs/me.pem\"\n", 1)
    assert text != config.paper_text()
    (tmp_path / "study.toml").write_text(text)
    cfg = config.load(tmp_path / "study.toml")
    assert cfg.run.tls_ca_file == str(tmp_path / "certs" / "ca.pem")
    assert cfg.run.tls_cert == str(tmp_path / "certs" / "me.pem")


def _listening(pid: int) -> set[int]:
    import psutil
    try:
        return {c.laddr.port for c in psutil.Process(pid).net_connections("inet")
                if c.status == psutil.CONN_LISTEN}
    except psutil.NoSuchProcess:
        return set()


def test_the_local_cluster_serves_no_http(fmu_path):
    import psutil
    from distributed.comm import get_address_host_port
    me = psutil.Process()
    # What listens already (another test's cluster) is not this executor's.
    before, children = _listening(me.pid), {c.pid for c in me.children(recursive=True)}
    ex = DaskExecutor(_spec(fmu_path), workers=1)
    try:
        info = ex.client.scheduler_info()
        comm = {get_address_host_port(ex._cluster.scheduler.address)[1]}
        comm |= {get_address_host_port(a)[1] for a in info["workers"]}
        comm |= {get_address_host_port(w["nanny"])[1] for w in info["workers"].values()}
        listening = _listening(me.pid) - before
        for child in me.children(recursive=True):
            if child.pid not in children:
                listening |= _listening(child.pid)
        assert listening == comm  # the comms alone: no dashboard, no metrics server
        assert "dashboard" not in info["services"]
    finally:
        ex.close()


def test_no_other_client_can_connect_to_the_local_cluster(fmu_path):
    from distributed import Client
    from distributed.security import Security
    ex = DaskExecutor(_spec(fmu_path), workers=1)
    try:
        address = ex._cluster.scheduler.address
        assert address.startswith("tls://")  # its own certificate, made for it
        with pytest.raises(TypeError, match="TLS expects"):  # distributed's word for no TLS
            Client(address, timeout=2, security=Security())
        with pytest.raises((OSError, TimeoutError)):  # a certificate it did not make
            Client(address, timeout=2, security=Security.temporary())
        assert all(e.ok for e in ex.map(DESIGNS[:1]))
    finally:
        ex.close()
