"""Scale-out on Dask distributed: frames as tasks on a cluster (``--scheduler tcp://HOST:PORT``) or on a local
cluster of worker processes bound to loopback (``--workers N``).

The client resolves every frame's optics first (a USD stage stays on the client), then submits one task per
frame carrying plain, picklable parameters. Each worker process keeps its own DPSF-bank and kernel-spectrum
caches, so a bank is built once per worker and optics, not once per frame. Dask reruns the tasks of a worker
that dies; frames are written atomically and deterministically, so a rerun task rewrites the same bytes and no
frame is lost or half-written.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace

from rays_vfx.errors import InputError
from rays_vfx.memory import retain_freed_memory
from rays_vfx.pipeline.job import BankCache, FrameOptics
from rays_vfx.pipeline.sequence import SequenceJob, render_sequence
from rays_vfx.render.convolve import SpectrumCache


@dataclass(frozen=True)
class FrameTask:
    """One frame of a job, as sent to a worker."""

    job: SequenceJob
    frame: int
    optics: FrameOptics | None


_WORKER_BANKS = BankCache(max_entries=16)
_WORKER_SPECTRA = SpectrumCache()


def _run_frame(task: FrameTask) -> tuple[int, str]:
    """On a worker: render one frame with the worker's own caches."""
    retain_freed_memory()
    job = replace(task.job, frames=[task.frame], optics_at=_Fixed(task.optics), banks=_WORKER_BANKS,
                  spectra=_WORKER_SPECTRA)  # fmt: skip
    ((frame, status, _report),) = list(render_sequence(job))
    return frame, status


@dataclass(frozen=True)
class _Fixed:
    """Picklable stand-in for a per-frame optics function: always the same optics."""

    optics: FrameOptics | None

    def __call__(self, _frame: int) -> FrameOptics | None:
        return self.optics


def render_on_cluster(job: SequenceJob, *, scheduler: str | None = None, workers: int = 0) -> Iterator[tuple[int, str]]:
    """Render ``job``'s frames as Dask tasks; yields (frame, status) as frames complete."""
    from dask.distributed import Client, LocalCluster, as_completed

    render_sequence(job)  # validates patterns and colour before any task (the returned generator is not run)
    shipped = replace(job, optics_at=_Fixed(None), banks=BankCache(), spectra=SpectrumCache())
    tasks = [FrameTask(shipped, frame, job.optics_at(frame)) for frame in job.frames]
    if scheduler:
        client = Client(scheduler, timeout="20s")
        cluster = None
    elif workers > 0:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)  # fmt: skip
        client = Client(cluster)
    else:
        raise InputError("distributed rendering needs --scheduler ADDRESS or --workers N")
    try:
        futures = client.map(_run_frame, tasks, key=[f"rays-frame-{t.frame}" for t in tasks], retries=2, pure=False)
        for future in as_completed(futures):
            yield future.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
