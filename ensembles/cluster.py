"""Chunks of a campaign as tasks on an existing ``dask.distributed`` cluster (``run
--scheduler ADDRESS``; docs/cluster.md shows how to start one, also under a batch system).

Each store chunk (:func:`ensembles.store.store_chunk` realisations of one case) is one task,
:func:`run_chunk_task`, which returns the chunk's :class:`~ensembles.chunks.CaseResult`
(per-realisation summaries, a few kB per chunk) to the client. **The client writes the
store** as tasks complete, with the same :func:`ensembles.store.write_chunk` (region, then
the ``done`` flag) as a local run. Why the client and not the workers:

* one writer: no two processes ever touch the store, so the atomicity argument of
  :mod:`ensembles.store` carries over unchanged, and nothing needs a lock;
* the workers need no access to the store's file system (batch nodes often only share a
  scratch file system with the login node, or none);
* the results are small next to the work (R x n_w x 7 doubles per chunk against minutes of
  integration), so the client is never the bottleneck.

A worker initialises Taichi once per process (:func:`taichi_rail.backend.init` keeps
module-level state) and the compiled kernels live in ``taichi_rail.kernels``' module-level
cache, so every task after a worker's first reuses them; parsed campaigns are cached per
worker by their SHA-256, and the plan of a case (:func:`ensembles.case_plan.plan_case`: its
model, time step and stability bound) by the campaign's SHA-256 and the case's position, so a
worker plans a case once for all the chunks of it that it runs (it keeps the last
:data:`PLAN_CACHE_SIZE` cases it planned). A task runs the same
:func:`ensembles.chunks.run_case` as a local run. Taichi's runtime is not meant for
concurrent kernel launches from several threads, so a module-level lock runs one chunk at a
time per worker process: start workers with ``--nthreads 1`` and as many ``--nworkers`` as
you want processes.

Fault tolerance is Dask's: when a worker dies, the scheduler reruns the tasks it was running
or whose results it held on the other workers (up to ``distributed.scheduler.
allowed-failures`` deaths per task); a rerun gives the same numbers, because a chunk's
inputs depend only on ``(seed, case, realisation)``. If the client itself is killed, the
store holds the chunks written so far and ``run --resume`` continues.
"""

from __future__ import annotations

import re
import socket
import struct
import threading
import uuid
from collections import OrderedDict
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from taichi_rail.backend import BackendError
from taichi_rail.errors import ModelError

from .case_plan import CasePlan, plan_case
from .chunks import CaseResult, run_case

if TYPE_CHECKING:
    from .case import Case

_LOCK = threading.Lock()
_PLANS: OrderedDict[tuple[str, int], CasePlan] = OrderedDict()
PLAN_CACHE_SIZE = 4
"""Case plans a worker process keeps (the most recently used): the chunks are submitted case
by case, so a worker seldom comes back to an older case; a plan holds the case's model (on a
fixed mesh its dense matrices, a few MB)."""


class ClusterError(ModelError):
    """The Dask scheduler cannot be reached or is unusable; the message says what to do."""

    def __init__(self, message: str) -> None:
        ValueError.__init__(self, message)
        self.key, self.value, self.allowed = "--scheduler", None, message


def _campaign(text: str, base: str | None = None):
    from .spec import campaign_from_text

    return campaign_from_text(text, base)


def _plan(text: str, case_pos: int, case: Case) -> CasePlan:
    """The plan of ``case``, at position ``case_pos`` of the campaign ``text``, planned once
    per worker process (the last :data:`PLAN_CACHE_SIZE` kept)."""
    from .store import sha256

    key = (sha256(text), case_pos)
    if key in _PLANS:
        _PLANS.move_to_end(key)
    else:
        _PLANS[key] = plan_case(case)
        while len(_PLANS) > PLAN_CACHE_SIZE:
            _PLANS.popitem(last=False)
    return _PLANS[key]


def run_chunk_task(text: str, case_pos: int, start: int, stop: int, size: int, arch: str,
                   threads: int | None, base: str | None = None) -> CaseResult:
    """Run realisations ``[start, stop)`` of case ``case_pos`` of the campaign ``text``
    (``size`` realisations per case) on this worker; returns a
    :class:`~ensembles.chunks.CaseResult`.

    Initialises Taichi on the worker's first task (``arch``, ``threads`` and the campaign's
    ``run.precision``) and reuses it, the compiled kernels and the case's plan afterwards
    (module docstring; a worker initialised for the other precision refuses the task).
    ``base``: the folder of relative measured-profile files (``irregularity.file``), which
    the worker must be able to read at that path.
    """
    from taichi_rail import backend

    with _LOCK:
        campaign = _campaign(text, base)
        backend.init(arch, threads, campaign.precision)
        case = campaign.cases[case_pos]
        return run_case(case, campaign.seed, size=size, realisations=range(start, stop),
                        plan=_plan(text, case_pos, case))


def connect(address: str, timeout: float = 30.0):
    """A ``distributed.Client`` for the scheduler at ``address`` (``tcp://HOST:PORT``).

    Raises :class:`ClusterError` if ``distributed`` is not installed or the scheduler does
    not answer within ``timeout`` [s].
    """
    try:
        from distributed import Client
    except ImportError:
        raise ClusterError("--scheduler needs dask.distributed: pip install "
                           "'taichi-rail[cluster]'") from None
    _check_reachable(address)
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"cannot reach the Dask scheduler at {address!r} ({exc}); start "
                           "one with `dask scheduler` and workers with `dask worker ADDRESS "
                           "--nthreads 1`, see docs/cluster.md") from None


ADDRESS = re.compile(r"^(?:(tcp|tls|ws|wss|ucx|inproc)://)?([^/\s:]+|\[[0-9a-fA-F:]+\]):(\d{1,5})$")
"""A scheduler address: ``[PROTOCOL://]HOST:PORT``."""
PROBE_TIMEOUT = 5.0
"""Seconds a TCP probe of the scheduler's port may take before the address is refused."""


HANDSHAKE_MAX = 2**20
"""Largest first message [bytes] taken for a Dask scheduler's handshake (it is about 200):
a server of another kind answers with bytes that read as an absurd length (an HTTP reply
gave Dask a MemoryError for 3.07 EiB)."""


def _check_reachable(address: str) -> None:
    """Refuse at once an address that is not ``[tcp://]HOST:PORT`` with a port in
    [1, 65535], and a scheduler that refuses the connection, does not answer within
    :data:`PROBE_TIMEOUT`, or does not answer as a Dask scheduler: a scheduler sends its
    handshake as soon as a connection opens (``distributed.comm``), so the probe reads the
    length of that first message and closes (instead of Dask's retries until its 30 s
    time-out, a hang on a silent server, or a MemoryError on another server's reply).
    Other protocols (``tls://`` needs certificates, ``inproc://`` lives in one process) are
    refused: the command line runs on ``tcp://``."""
    m = ADDRESS.match(address)
    if m is None:
        raise ClusterError(f"--scheduler = {address!r} is not an address: expected "
                           "[tcp://]HOST:PORT, e.g. tcp://127.0.0.1:8786 (docs/cluster.md)")
    protocol, host, port = m.group(1) or "tcp", m.group(2).strip("[]"), int(m.group(3))
    if protocol != "tcp":
        raise ClusterError(f"--scheduler = {address!r}: only tcp:// schedulers are supported "
                           f"({protocol}:// is not; docs/cluster.md)")
    if not 1 <= port <= 65535:
        raise ClusterError(f"--scheduler = {address!r}: the port {port} is not in [1, 65535]")
    help_ = ("start one with `dask scheduler` and workers with `dask worker ADDRESS "
             "--nthreads 1`, see docs/cluster.md")
    try:
        with socket.create_connection((host, port), timeout=PROBE_TIMEOUT) as probe:
            probe.settimeout(PROBE_TIMEOUT)
            head = b""
            while len(head) < 8:
                part = probe.recv(8 - len(head))
                if not part:
                    break
                head += part
    except TimeoutError:
        raise ClusterError(f"{address!r} does not answer as a Dask scheduler (no handshake "
                           f"within {PROBE_TIMEOUT:g} s); {help_}") from None
    except OSError as exc:
        raise ClusterError(f"cannot reach the Dask scheduler at {address!r} "
                           f"({exc.strerror or type(exc).__name__}); {help_}") from None
    length = struct.unpack("Q", head)[0] if len(head) == 8 else 0  # Dask's own header
    if not 0 < length <= HANDSHAKE_MAX:
        raise ClusterError(f"{address!r} is not a Dask scheduler (its first bytes are not a "
                           f"Dask message); {help_}")


def run_chunks(address: str, campaign, chunks: Sequence[tuple[int, range, int]], *,
               arch: str, threads: int | None,
               on_result: Callable[[int, range, Any], None]) -> None:
    """Submit ``chunks`` (``(case_pos, realisations, size)``) as tasks to the scheduler at
    ``address`` and call ``on_result(case_pos, realisations, result)`` in this process as
    each completes (in completion order). Returns when all are done; a task's exception is
    raised here (after the chunks completed before it were handed to ``on_result``)."""
    if not chunks:
        return
    from distributed import as_completed

    client = connect(address)
    try:
        tag = uuid.uuid4().hex[:8]
        futures = {}
        for pos, rng, size in chunks:
            fut = client.submit(run_chunk_task, campaign.text, pos, rng.start, rng.stop, size,
                                arch, threads, getattr(campaign, "base", None) or None,
                                pure=False,
                                key=f"taichi-rail-{tag}-case{pos}-r{rng.start}")
            futures[fut] = (pos, rng)
        with client.as_current():
            for fut in as_completed(list(futures)):
                pos, rng = futures.pop(fut)
                try:
                    result = fut.result()
                except BackendError as exc:
                    raise ClusterError(f"a worker cannot run this chunk: {exc}; restart the "
                                       "workers (`dask worker ...`) or pass the --arch and "
                                       "--threads they were started with") from None
                on_result(pos, rng, result)
                fut.release()
    finally:
        client.close()
