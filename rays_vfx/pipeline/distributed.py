"""Scale-out on Dask distributed: a graph's frames as tasks on a cluster (``--scheduler tcp://HOST:PORT``) or on
a local cluster of worker processes bound to loopback (``--workers N``).

The client checks the job, then submits one task per frame carrying the graph's document (its JSON: the same
graph ``--save-graph`` writes) and the frame. Each worker runs the frame with the sequence executor and keeps its
own DPSF-bank, spectrum and result caches, so a bank is built once per worker and optics, not once per frame.
Workers read the frames and USD stages themselves (a farm's shared storage). Dask reruns the tasks of a worker
that dies; frames are written atomically and deterministically, so a rerun task rewrites the same bytes and no
frame is lost or half-written.
"""

from __future__ import annotations

import functools
import json
import logging
import re
import socket
import threading
from collections.abc import Iterator
from dataclasses import dataclass

from rays_vfx.errors import InputError, MissingFileError, NumericalError, OutputError, RaysError, ServiceError
from rays_vfx.io.documents import parse_json
from rays_vfx.io.limits import apply_process_limits
from rays_vfx.pipeline.executors import check_job, run_frames
from rays_vfx.pipeline.graph import Graph, graph_from_document

#: Seconds to reach a scheduler (TCP connect and Dask handshake), and to wait for the first worker.
CONNECT_TIMEOUT_S = 4.0
_ADDRESS = re.compile(r"^(tcp|tls|inproc|ucx|ws|wss)://(\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


@dataclass(frozen=True)
class FrameTask:
    """One frame of a graph, as sent to a worker: the graph's document (JSON text) and the frame."""

    graph: str
    frame: int
    overwrite: bool


@functools.lru_cache(maxsize=4)
def _graph(document: str) -> Graph:
    return graph_from_document(parse_json(document, "graph"), "graph")


def _run_frame(task: FrameTask) -> tuple[int, str]:
    """On a worker: run one frame with the worker's own caches; a rays_vfx error comes back as its message (not
    a remote traceback) for the client to raise."""
    apply_process_limits()
    try:
        ((frame, status, _report),) = list(run_frames(_graph(task.graph), [task.frame], overwrite=task.overwrite))
    except RaysError as error:
        return task.frame, f"error {type(error).__name__}: {error}"
    return frame, status


def _errors() -> dict[str, type[RaysError]]:
    return {kind.__name__: kind for kind in (InputError, MissingFileError, OutputError, NumericalError, RaysError)}


def check_address(address: str) -> tuple[str, int]:
    """(host, port) of a scheduler address like tcp://10.0.0.5:8786, or InputError naming it."""
    match = _ADDRESS.match(address.strip())
    if not match or not 0 < int(match.group(3)) < 65536:
        raise InputError(f"--scheduler {address!r}: expected an address like tcp://HOST:PORT")
    return match.group(2).strip("[]"), int(match.group(3))


def connect(address: str):
    """A Dask client of the scheduler at ``address``, within :data:`CONNECT_TIMEOUT_S`: the TCP connection is
    tried first (a refused or unreachable address fails at once, naming it), then the Dask handshake on a
    thread with a deadline (a server that accepts and never answers, or is not a Dask scheduler, cannot hang
    the job)."""
    from dask.distributed import Client

    host, port = check_address(address)
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as error:
        raise ServiceError(f"--scheduler {address}: cannot connect: {error.strerror or error}") from None
    result: list = []

    def handshake() -> None:
        try:
            result.append(Client(address, timeout=f"{CONNECT_TIMEOUT_S}s"))
        except BaseException as error:  # noqa: BLE001 (reported on the caller's thread)
            result.append(error)

    thread = threading.Thread(target=handshake, daemon=True, name="rays-dask-connect")
    thread.start()
    thread.join(CONNECT_TIMEOUT_S + 2)
    if not result or isinstance(result[0], BaseException):
        why = "no Dask answer" if not result else " ".join(str(result[0]).split())[:200] or type(result[0]).__name__
        raise ServiceError(
            f"--scheduler {address}: not a Dask scheduler answering within {CONNECT_TIMEOUT_S:g} s ({why})"
        )
    return result[0]


def render_on_cluster(
    graph: Graph, frames: list[int], *, scheduler: str | None = None, workers: int = 0, overwrite: bool = False
) -> Iterator[tuple[int, str]]:
    """Run ``graph``'s frames as Dask tasks; yields (frame, status) as frames complete. A frame that fails on a
    worker raises the same rays_vfx error here, in one line."""
    from dask.distributed import LocalCluster, as_completed

    check_job(graph, frames)  # every check before any task
    document = json.dumps(graph.document(), sort_keys=True)
    tasks = [FrameTask(document, frame, overwrite) for frame in frames]
    cluster = None
    if scheduler:
        client = connect(scheduler)
    elif workers > 0:
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.CRITICAL,
        )
        client = connect(cluster.scheduler_address)
    else:
        raise InputError("distributed rendering needs --scheduler ADDRESS or --workers N")
    try:
        futures = client.map(_run_frame, tasks, key=[f"rays-frame-{t.frame}" for t in tasks], retries=2, pure=False)
        for future in as_completed(futures):
            frame, status = future.result()
            if status.startswith("error "):
                kind, _, message = status[6:].partition(": ")
                raise _errors().get(kind, RaysError)(message)
            yield frame, status
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
