"""``run --scheduler``: chunks on a dask.distributed cluster started here on 127.0.0.1 (a
scheduler and two single-threaded worker processes): the same store and JSON as a local
run, and no chunk lost when a worker is SIGKILLed mid-run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from test_resume import DATA, assert_same_store, campaign_text, comparable, stored

from ensembles import runner, store
from ensembles.spec import load_campaign

distributed = pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.filterwarnings("ignore:case .* recording window:UserWarning")


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    from taichi_rail import backend

    backend.init("cpu")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker --no-nanny --nthreads 1`` processes on
    127.0.0.1; yields ``(address, {worker_address: Popen})``."""
    tmp = tmp_path_factory.mktemp("dask")
    sched_file = tmp / "scheduler.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    dask = [sys.executable, "-m", "dask"]
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)],
                              cwd=tmp, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        t0 = time.monotonic()
        while not sched_file.exists():
            assert time.monotonic() - t0 < 60, "scheduler did not start"
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        workers = [subprocess.Popen([*dask, "worker", address, "--host", "127.0.0.1",
                                     "--nthreads", "1", "--no-nanny", "--no-dashboard",
                                     "--local-directory", str(tmp / f"w{i}")],
                                    cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL) for i in range(2)]
        procs += workers
        with distributed.Client(address, timeout=60, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=60)
            pids = client.run(os.getpid)
        by_pid = {w.pid: w for w in workers}
        yield address, {addr: by_pid[pid] for addr, pid in pids.items()}
    finally:
        if sched_file.exists():
            try:  # closes the scheduler and its workers
                with distributed.Client(json.loads(sched_file.read_text())["address"],
                                        timeout=10, set_as_default=False) as client:
                    client.shutdown()
            except (OSError, TimeoutError):
                pass
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    path = tmp_path_factory.mktemp("local") / "local.zarr"
    return path, runner.run_campaign(load_campaign(campaign_text()), out=path, arch="cpu")


def test_scheduler_run_is_identical_to_the_local_run(tmp_path, cluster, local):
    address, _ = cluster
    path = tmp_path / "dask.zarr"
    out = runner.run_campaign(load_campaign(campaign_text()), out=path, arch="cpu",
                              threads=1, scheduler=address)
    assert_same_store(path, local[0])
    assert comparable(out) == comparable(local[1])
    assert store.open_store(path).attrs["scheduler"] == address


def test_a_killed_worker_loses_no_chunk(tmp_path, cluster, local):
    """SIGKILL the worker that is running a chunk once two chunks are in the store: Dask
    reruns its tasks on the other worker; the store is complete and identical."""
    address, workers = cluster
    path = tmp_path / "kill.zarr"
    camp = load_campaign(campaign_text(size=48, name="k"))
    reference = tmp_path / "ref.zarr"
    ref_out = runner.run_campaign(camp, out=reference, arch="cpu")
    box: dict = {}

    def client_side():
        try:
            box["out"] = runner.run_campaign(camp, out=path, arch="cpu", threads=1,
                                             scheduler=address)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the test thread
            box["error"] = exc

    thread = threading.Thread(target=client_side)
    thread.start()
    victim = None
    with distributed.Client(address, timeout=30, set_as_default=False) as client:
        t0 = time.monotonic()
        while victim is None:
            assert thread.is_alive() and time.monotonic() - t0 < 120, box
            flags = store.done_flags(path) if path.exists() else np.zeros(1)
            busy = [w for w, tasks in client.processing().items() if tasks]
            if flags.sum() >= 2 and busy:
                victim = busy[0]
                workers[victim].send_signal(signal.SIGKILL)
                workers[victim].wait()
                killed_at = int(store.done_flags(path).sum())
            time.sleep(0.01)
        thread.join(timeout=300)
        assert not thread.is_alive()
        survivors = list(client.scheduler_info()["workers"])
    assert "error" not in box, box.get("error")
    assert victim not in survivors and len(survivors) == 1
    assert killed_at < store.done_flags(path).size  # killed mid-run
    assert store.done_flags(path).all()
    assert store.check_integrity(path)  # the digests right after a worker was lost
    a, b = stored(path), stored(reference)
    for name in DATA:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert comparable(box["out"]) == comparable(ref_out)


def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    from ensembles import cli, cluster

    with pytest.raises(cluster.ClusterError, match="cannot reach the Dask scheduler"):
        cluster.connect("tcp://127.0.0.1:9", timeout=1)
    camp = tmp_path / "c.toml"
    camp.write_text(campaign_text())
    connect = cluster.connect
    monkeypatch.setattr(cluster, "connect", lambda address: connect(address, timeout=1))
    code = cli.main(["run", str(camp), "--out", str(tmp_path / "c.zarr"), "--arch", "cpu",
                     "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "dask scheduler" in err
    assert not (tmp_path / "c.zarr").exists()  # refused before the store is created


def _server(reply: bytes | None):
    """A local TCP server that accepts one connection and sends ``reply`` (or nothing)."""
    import socket

    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]

    def serve():
        conn, _ = srv.accept()
        if reply is not None:
            conn.sendall(reply)
        time.sleep(3.0)
        conn.close()
        srv.close()

    threading.Thread(target=serve, daemon=True).start()
    return f"tcp://127.0.0.1:{port}"


@pytest.mark.parametrize(("reply", "expected"), [
    (None, "does not answer as a Dask scheduler"),
    (b"HTTP/1.0 400 Bad Request\r\n\r\n", "is not a Dask scheduler"),
    (b"SSH-2.0-OpenSSH_9.2\r\n", "is not a Dask scheduler")])
def test_a_server_that_is_not_a_scheduler_is_one_line_at_once(reply, expected, monkeypatch):
    """A silent server hung Dask's client past 120 s, an HTTP reply gave it a MemoryError
    (a "3.07 EiB" message): the probe reads the handshake's length and refuses."""
    from ensembles import cluster

    monkeypatch.setattr(cluster, "PROBE_TIMEOUT", 0.5)
    t0 = time.perf_counter()
    with pytest.raises(cluster.ClusterError, match=expected):
        cluster.connect(_server(reply))
    assert time.perf_counter() - t0 < 2.5


@pytest.mark.parametrize(("address", "expected"), [
    ("tcp://127.0.0.1:99999", "not in [1, 65535]"), ("tls://127.0.0.1:8786", "only tcp://"),
    ("inproc://127.0.0.1:8786", "only tcp://")])
def test_addresses_the_command_line_cannot_use_are_refused(address, expected):
    from ensembles import cluster

    with pytest.raises(cluster.ClusterError, match=expected.replace("[", r"\[")):
        cluster.connect(address)
