"""Executors: a graph evaluated over frames. The sequence executor resumes, writes on a background thread while
the next frame renders, and keeps caches across frames; the Dask executor (:mod:`rays_vfx.pipeline.distributed`)
runs it frame by frame on workers.

While frame N renders, frame N − 1 is written (:mod:`rays_vfx.pipeline.writer`) and frame N + 1 read (the
graph's prefetching nodes, computed on a thread: EXR decoding releases the GIL).

Resume: every Write records ``rays:jobHash``, its node hash: the input's bytes, every parameter of every node
upstream, the OCIO config's content and the code's identity. A rerun skips a frame whose outputs carry that hash
and whose pixels all decode (a frame truncated after it was written is rendered again); a killed run leaves at
most a hidden temporary file, removed on the next run (found by its exact name). ``overwrite`` renders all.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from rays_vfx.compute.cache import ByteCache
from rays_vfx.compute.passes import compiling_ahead
from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.color import check_output_format
from rays_vfx.io.exr import is_complete, recorded_attribute
from rays_vfx.io.limits import cache_share_bytes
from rays_vfx.io.paths import remove_stale_temporaries
from rays_vfx.io.sequence import frames_on_disk, is_sequence
from rays_vfx.pipeline.frame import FrameReport, shared_banks, shared_spectra
from rays_vfx.pipeline.graph import Graph
from rays_vfx.pipeline.node import Node
from rays_vfx.pipeline.writer import BackgroundWriter, delivering
from rays_vfx.renderer.composite import FRAME_CALL_ORDER

FrameStatus = tuple[int, str, FrameReport | None]
_RESULTS: list[ByteCache] = []


def shared_results() -> ByteCache:
    """The process's cache of frame-independent node results (a still's Read, a constant lens's bank)."""
    if not _RESULTS:
        _RESULTS.append(ByteCache(cache_share_bytes("results")))
    return _RESULTS[0]


def writers(graph: Graph) -> list[str]:
    """The graph's nodes that write files (those that say which), upstream first."""
    return [name for name in graph.order() if type(graph.nodes[name]).writes is not Node.writes]


def check_job(graph: Graph, frames: list[int]) -> None:
    """Before any frame: every input sequence has frames on disk, no output is an input, and several frames need
    a frame pattern in every output."""
    graph.check_outputs(frames_with_inputs(graph, frames))
    for name in writers(graph):
        path = str(graph.nodes[name].params.get("path", ""))
        check_output_format(path)
        if len(frames) > 1 and not is_sequence(path):
            raise InputError(
                f"output {path!r} has no frame pattern (####, %04d or $F4) but {len(frames)} frames are rendered"
            )


def frames_with_inputs(graph: Graph, frames: list[int]) -> list[int]:
    """The ``frames`` whose every input sequence has its file on disk, found by one folder listing a sequence; a
    sequence with none of them is a MissingFileError naming its pattern (exit 3: a farm retries once the frames
    exist). A frame missing among present ones fails in turn, as it is read."""
    present = frames
    for pattern in dict.fromkeys(p for name in graph.order() for p in graph.nodes[name].sequences()):
        on_disk = frames_on_disk(pattern)
        if on_disk.isdisjoint(frames):
            asked = f"frame {frames[0]}" if len(frames) == 1 else f"frames {frames[0]}..{frames[-1]} ({len(frames)})"
            raise MissingFileError(f"{pattern}: no file of the sequence on disk for {asked}")
        present = [frame for frame in present if frame in on_disk]
    return present


def run_frames(graph: Graph, frames: list[int], *, overwrite: bool = False) -> Iterator[FrameStatus]:
    """Evaluate ``graph`` frame by frame, yielding (frame, status, report): status "rendered", "passed through"
    (no depth of field) or "up to date" (resumed; no report). Every check runs before the first frame."""
    check_job(graph, frames)
    return _frames(graph, frames, overwrite)


def _frames(graph: Graph, frames: list[int], overwrite: bool) -> Iterator[FrameStatus]:
    names = writers(graph)
    ahead = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rays-read-ahead")
    prefetched: tuple[int, Future] | None = None
    # write N − 1 and read N + 1 beside N; on a fresh install, the compiled passes are compiled on both cores
    with compiling_ahead(FRAME_CALL_ORDER), BackgroundWriter() as writer, delivering(writer.submit), ahead:
        for position, frame in enumerate(frames):
            targets = {name: graph.nodes[name].writes(frame) for name in names}  # (a file per view with %V)
            for target in (path for paths in targets.values() for path in paths):
                remove_stale_temporaries(target)
            start = time.perf_counter()
            hashes = graph.hashes(frame)
            if not overwrite and targets and all(_done(t, hashes[n]) for n, ts in targets.items() for t in ts):
                yield frame, "up to date", None
                continue
            ready = {}
            if prefetched is not None and prefetched[0] == frame:
                ready = {n: r for n, (h, r) in _result(prefetched[1]).items() if hashes.get(n) == h}
            upcoming = frames[position + 1] if position + 1 < len(frames) else None
            prefetched = (upcoming, ahead.submit(graph.prefetch, upcoming)) if upcoming is not None else None
            results = graph.evaluate(frame, hashes, shared_results(), ready)
            shared_spectra().end_generation()  # spectra and banks this frame did not use are not kept for the next
            shared_banks().end_generation()
            written = [results[name] for name in names]
            report = getattr(written[0], "report", None) if written else None
            if report is not None:
                report.seconds["frame"] = time.perf_counter() - start
            yield frame, getattr(written[0], "status", "evaluated") if written else "evaluated", report


def _result(future: Future) -> dict:
    """A read-ahead's results; one that failed is simply computed again in turn (and reports its own error)."""
    try:
        return future.result()
    except Exception:  # noqa: BLE001 (the frame's own evaluation raises it, in order)
        return {}


def _done(target: Path, key: str) -> bool:
    return recorded_attribute(target, "rays:jobHash") == key and is_complete(target)
