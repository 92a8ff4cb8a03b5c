"""Deep EXR samples decoded in bulk: every chunk's pixel-offset table and sample data straight into flat numpy
arrays, with no per-pixel Python objects.

The OpenEXR Python binding returns a deep channel as one numpy array per pixel (12 million objects for a 1080p
frame at three samples per pixel and six channels: 3 s of reading plus seconds of gathering them up), and the
OpenImageIO binding reads one value per call. Neither exposes the OpenEXR core library's chunk reads, so this
module reads the chunks itself, after the OpenEXR file layout (openexr.com, "OpenEXR File Layout": "Deep Data"
and "Chunk Layout"): a deep scanline or one-level deep tiled part of a single- or multi-part file (a stereo
render's views are a part each), uncompressed, RLE or ZIPS (run
lengths or zlib, then the byte predictor and the two-half interleave both compressors apply): every compression
OpenEXR allows for deep data (its writer refuses ZIP, PIZ and the lossy ones there). Anything else (mip-mapped
tiles) is read through the binding, with one log line saying why. Chunks are decoded on two
threads (zlib and the compiled passes release the GIL).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rays_vfx.compute.passes import compiled_pass
from rays_vfx.errors import InputError

_MAGIC = 20000630
_TILED, _LONG_NAMES, _DEEP, _MULTIPART = 0x200, 0x400, 0x800, 0x1000
_NONE, _RLE, _ZIPS = 0, 1, 2
#: What the decoder takes, by OpenEXR compression number.
_COMPRESSIONS = {_NONE: "none", _RLE: "RLE", _ZIPS: "ZIPS"}


class NotDecoded(Exception):
    """A valid deep file in a layout this module does not decode (the message says which)."""


#: OpenEXR pixel types: UINT, HALF, FLOAT.
_DTYPES = {0: np.dtype("<u4"), 1: np.dtype("<f2"), 2: np.dtype("<f4")}
_SCANLINE_CHUNK = struct.Struct("<iQQQ")  # y, packed offset-table size, packed and unpacked sample-data sizes
_TILE_CHUNK = struct.Struct("<iiiiQQQ")  # tile x, tile y, level x, level y, then the same three sizes


@dataclass(frozen=True)
class DeepLayout:
    """Where a deep part's samples are: data window size and first row, channels (name, OpenEXR pixel type) in
    file order, compression, tile size (None: scanlines) and each chunk's byte offset."""

    width: int
    height: int
    #: The data window's first row (scanline chunks name absolute rows; tiles count from the window's corner).
    y_origin: int
    channels: tuple[tuple[str, int], ...]
    compression: int
    tile: tuple[int, int] | None
    offsets: np.ndarray
    #: The part's number, which each of its chunks starts with in a multi-part file (None: single-part).
    part: int | None = None


def read_deep_samples(
    path: Path, names: Sequence[str], max_samples: int, part: int = 0, data: bytes | None = None
) -> tuple[np.ndarray, list[np.ndarray]]:
    """(samples per pixel (H, W) int64, one float32 array per channel of ``names`` with every sample in
    row-major pixel order) of a deep EXR. A chunk that says it holds more than ``max_samples`` samples is refused
    before it is inflated. :class:`NotDecoded` says the file is a layout this module does not decode. ``data``:
    the file's bytes, where the caller has them (the parts of one file)."""
    data = path.read_bytes() if data is None else data
    layout = deep_layout(data, path, part)
    known = dict(layout.channels)
    missing = [name for name in names if name not in known]
    if missing:
        raise InputError(f"{path}: deep image lacks channel(s) {missing}")
    if any(t not in _DTYPES for _, t in layout.channels):
        raise InputError(f"{path}: deep image has a channel of unknown pixel type")
    offsets = [int(offset) for offset in layout.offsets]
    bands = [offsets[k::_READERS] for k in range(_READERS)]  # inflated on threads: zlib releases the GIL
    with ThreadPoolExecutor(max_workers=_READERS, thread_name_prefix="rays-deep-read") as pool:
        found = pool.map(lambda band: [_inflate(data, offset, layout, path, max_samples) for offset in band], bands)
        chunks = sorted((chunk for band in found for chunk in band), key=lambda chunk: chunk.offset)
    counts = np.zeros((layout.height, layout.width), np.int64)
    parts = [_parse(chunk, layout, path) for chunk in chunks]
    for chunk, (chunk_counts, _) in zip(chunks, parts, strict=True):
        counts[chunk.rows, chunk.cols] = chunk_counts
    order = _sample_order(chunks, parts, layout) if layout.tile else None
    columns = []
    for name in names:
        values = np.concatenate([part[1][name] for part in parts], dtype=np.float32)
        columns.append(values if order is None else values[order])
    return counts, columns


def deep_layout(data: bytes, path: Path, part: int = 0) -> DeepLayout:
    """The layout of part ``part`` of a deep file (single- or multi-part: then every part's header comes first,
    then every part's chunk table, and each chunk starts with its part's number); :class:`NotDecoded` for
    another kind, a damaged header an error."""
    try:
        magic, version = struct.unpack_from("<ii", data, 0)
    except struct.error:
        raise InputError(f"{path}: damaged or truncated deep image (no header)") from None
    if magic != _MAGIC:
        raise InputError(f"{path}: not an OpenEXR file")
    if not version & (_DEEP | _MULTIPART):
        raise NotDecoded("not a deep image")
    headers, position = [], 8
    while True:
        attributes, position = _header(data, position, path)
        headers.append(attributes)
        if not version & _MULTIPART or position >= len(data) or data[position] == 0:
            break
    position += 1 if version & _MULTIPART else 0  # (the null byte after the last header)
    if not 0 <= part < len(headers):
        raise InputError(f"{path}: has no part {part}")
    try:
        counts = [struct.unpack("<i", header["chunkCount"])[0] for header in headers]
        attributes = headers[part]
        kind = attributes["type"].rstrip(b"\0").decode()
        x0, y0, x1, y1 = struct.unpack("<iiii", attributes["dataWindow"])
        compression = attributes["compression"][0]
        channels = _channel_list(attributes["channels"])
    except (KeyError, struct.error, UnicodeDecodeError, IndexError):
        raise InputError(f"{path}: damaged deep image header") from None
    if any(c <= 0 for c in counts):
        raise InputError(f"{path}: damaged deep image header (chunk count)")
    count = counts[part]
    position += 8 * sum(counts[:part])
    if compression not in _COMPRESSIONS:
        raise NotDecoded(f"deep data with compression {compression}")
    if kind not in ("deepscanline", "deeptile"):
        raise NotDecoded(f"a part of type {kind!r}")
    tile = None
    if kind == "deeptile":
        tile_x, tile_y, mode = struct.unpack("<IIB", attributes.get("tiles", b"\0" * 9)[:9])
        if mode & 0x0F != 0:
            raise NotDecoded("mip- or rip-mapped deep tiles")
        if tile_x == 0 or tile_y == 0:
            raise InputError(f"{path}: damaged deep image header (tiles of size 0)")
        tile = (int(tile_y), int(tile_x))
    width, height = x1 - x0 + 1, y1 - y0 + 1
    if width <= 0 or height <= 0 or count <= 0 or position + 8 * count > len(data):
        raise InputError(f"{path}: damaged or truncated deep image (chunk table)")
    offsets = np.frombuffer(data, "<u8", count, position)
    return DeepLayout(width, height, y0, channels, compression, tile, offsets, part if len(headers) > 1 else None)


def _header(data: bytes, position: int, path: Path) -> tuple[dict[str, bytes], int]:
    """Attributes (name → raw value) of one header and the position after its terminating null byte."""
    attributes = {}
    try:
        while data[position] != 0:
            name_end = data.index(b"\0", position)
            type_end = data.index(b"\0", name_end + 1)
            (size,) = struct.unpack_from("<i", data, type_end + 1)
            start = type_end + 5
            if size < 0 or start + size > len(data):
                raise ValueError
            attributes[data[position:name_end].decode("latin-1")] = data[start : start + size]
            position = start + size
    except (IndexError, ValueError, struct.error):
        raise InputError(f"{path}: damaged or truncated deep image header") from None
    return attributes, position + 1


def _channel_list(raw: bytes) -> tuple[tuple[str, int], ...]:
    """(name, pixel type) of each entry of a ``chlist`` attribute."""
    channels, position = [], 0
    while raw[position] != 0:
        end = raw.index(b"\0", position)
        (pixel_type,) = struct.unpack_from("<i", raw, end + 1)
        channels.append((raw[position:end].decode("latin-1"), pixel_type))
        position = end + 17  # pixel type, pLinear and 3 reserved bytes, x and y sampling
    return tuple(channels)


#: Threads that inflate a file's chunks.
_READERS = 2


@dataclass(frozen=True)
class _Chunk:
    """A chunk located and decoded: the rows and columns it covers, its pixel-offset table and sample data."""

    offset: int
    rows: slice
    cols: slice
    table: np.ndarray
    samples: np.ndarray


def _inflate(data: bytes, offset: int, layout: DeepLayout, path: Path, max_samples: int) -> _Chunk:
    """Locate the chunk at byte ``offset`` and decode its two blocks (checking every size against the header's
    and ``max_samples`` before inflating)."""
    try:
        start_of_chunk = offset
        if layout.part is not None:  # a multi-part file's chunk names its part
            (number,) = struct.unpack_from("<i", data, offset)
            if number != layout.part:
                raise ValueError
            offset += 4
        if layout.tile is None:
            y, table_size, packed_size, unpacked_size = _SCANLINE_CHUNK.unpack_from(data, offset)
            start = offset + _SCANLINE_CHUNK.size
            rows, cols = slice(y - layout.y_origin, y - layout.y_origin + 1), slice(0, layout.width)
            if not 0 <= rows.start < layout.height:
                raise ValueError
        else:
            tile_x, tile_y, level_x, level_y, table_size, packed_size, unpacked_size = _TILE_CHUNK.unpack_from(
                data, offset
            )
            start = offset + _TILE_CHUNK.size
            th, tw = layout.tile
            rows = slice(tile_y * th, min((tile_y + 1) * th, layout.height))
            cols = slice(tile_x * tw, min((tile_x + 1) * tw, layout.width))
            if level_x or level_y or rows.start >= rows.stop or cols.start >= cols.stop or tile_x < 0 or tile_y < 0:
                raise ValueError
        pixels = (rows.stop - rows.start) * (cols.stop - cols.start)
        if unpacked_size > max_samples * sum(_DTYPES[t].itemsize for _, t in layout.channels):
            raise InputError(
                f"{path}: a deep chunk (byte {offset}) holds more than the {max_samples} samples "
                "allowed (RAYS_MAX_DEEP_SAMPLES)"
            )
        # a tile's table is stored at the full tile size when uncompressed, at the tile's own when zipped
        full = 4 * (layout.tile[0] * layout.tile[1] if layout.tile else layout.width)
        packed_table = data[start : start + table_size]
        packed_samples = data[start + table_size : start + table_size + packed_size]
        if len(packed_samples) != packed_size:
            raise ValueError
        compressed = layout.compression != _NONE
        table_packed = compressed and table_size not in (4 * pixels, full)  # (a block that would grow is stored)
        samples_packed = compressed and packed_size != unpacked_size
        table = (
            _unpack(packed_table, full, layout.compression) if table_packed else np.frombuffer(packed_table, np.uint8)
        )
        samples = (
            _unpack(packed_samples, unpacked_size, layout.compression)
            if samples_packed
            else np.frombuffer(packed_samples, np.uint8)
        )
        if not 4 * pixels <= len(table) <= full or len(samples) != unpacked_size:
            raise ValueError
    except (struct.error, zlib.error, ValueError):
        raise InputError(f"{path}: damaged or truncated deep image (chunk at byte {offset})") from None
    return _Chunk(start_of_chunk, rows, cols, table, samples)


def _unpack(packed: bytes, most: int, compression: int) -> np.ndarray:
    """A compressed block expanded to at most ``most`` bytes (more is damage: ValueError), its predictor and
    interleave undone."""
    if compression == _ZIPS:
        expanded = np.frombuffer(zlib.decompressobj().decompress(packed, most + 1), np.uint8)
    else:
        runs = np.empty(most + 1, np.uint8)
        expanded = runs[: _unrle(np.frombuffer(packed, np.int8), runs)]
        expanded.flags.writeable = False  # (the predictor pass reads a read-only block)
    if len(expanded) > most:
        raise ValueError
    out = np.empty(len(expanded), np.uint8)
    _undo_zip(expanded, out)
    return out


@compiled_pass("(Array(i1, 1, 'C', readonly=True), u1[::1])")
def _unrle(packed, out):  # pragma: no cover - compiled
    """OpenEXR's run-length decoding (ImfRle.cpp): a count byte c < 0 is followed by −c literal bytes, c ≥ 0 by
    one byte repeated c + 1 times. Returns the bytes written, or len(out) where they would not fit (damage)."""
    read, written, size, room = 0, 0, packed.size, out.size
    while read < size:
        count = np.int64(packed[read])
        read += 1
        if count < 0:
            if read - count > size or written - count > room:
                return room
            for k in range(-count):
                out[written + k] = np.uint8(packed[read + k])
            read -= count
            written -= count
        else:
            if read >= size or written + count + 1 > room:
                return room
            value = np.uint8(packed[read])
            for k in range(count + 1):
                out[written + k] = value
            read += 1
            written += count + 1
    return written


@compiled_pass("(Array(u1, 1, 'C', readonly=True), u1[::1])")
def _undo_zip(packed, out):  # pragma: no cover - compiled
    size = packed.size
    half = (size + 1) // 2  # the first half holds the even bytes, the second the odd ones
    value = 0
    for i in range(size):
        # each byte was stored as (its difference from the previous one) + 128
        value = packed[0] if i == 0 else (value + packed[i] + 128) & 0xFF
        out[2 * i if i < half else 2 * (i - half) + 1] = value


def _parse(chunk: _Chunk, layout: DeepLayout, path: Path):
    """A chunk's (h, w) sample counts and {channel: samples} from its decoded table and sample data."""
    table, samples = chunk.table, chunk.samples
    shape = (chunk.rows.stop - chunk.rows.start, chunk.cols.stop - chunk.cols.start)
    cumulative = table.view("<i4")[: shape[0] * shape[1]].astype(np.int64).reshape(shape)
    counts = np.diff(cumulative, axis=1, prepend=0)  # each row of the chunk counts from zero
    per_row = cumulative[:, -1]
    sizes = [_DTYPES[t].itemsize for _, t in layout.channels]
    if (counts < 0).any() or int(per_row.sum()) * sum(sizes) != samples.size:
        raise InputError(
            f"{path}: damaged deep image (chunk at byte {chunk.offset}: sample counts disagree with its data)"
        )
    if len(per_row) == 1:  # a scanline: each channel's samples in one run
        bounds = np.cumsum([0] + [int(per_row[0]) * size for size in sizes])
        runs = zip(layout.channels, bounds[:-1], bounds[1:], strict=True)
        return counts, {name: samples[a:b].view(_DTYPES[t]) for (name, t), a, b in runs}
    # rows one after another, each row's samples channel by channel
    row_start = np.concatenate([[0], np.cumsum(per_row * sum(sizes))[:-1]])
    first_sample = np.concatenate([[0], np.cumsum(per_row)[:-1]])
    sample_in_row = np.arange(int(per_row.sum())) - np.repeat(first_sample, per_row)
    row_of_sample = np.repeat(np.arange(len(per_row)), per_row)
    values, before = {}, 0
    for (name, pixel_type), size in zip(layout.channels, sizes, strict=True):
        start_byte = row_start[row_of_sample] + per_row[row_of_sample] * before + sample_in_row * size
        gathered = samples[start_byte[:, None] + np.arange(size)]
        values[name] = np.ascontiguousarray(gathered).view(_DTYPES[pixel_type]).reshape(-1)
        before += size
    return counts, values


def _sample_order(chunks: list[_Chunk], parts: list, layout: DeepLayout) -> np.ndarray:
    """For tiled files: the permutation that puts the tiles' samples (tile by tile) in row-major pixel order."""
    pixels = []
    for chunk, (counts, _) in zip(chunks, parts, strict=True):
        rows, cols = chunk.rows, chunk.cols
        index = np.arange(rows.start, rows.stop)[:, None] * layout.width + np.arange(cols.start, cols.stop)
        pixels.append(np.repeat(index.reshape(-1), counts.reshape(-1)))
    return np.argsort(np.concatenate(pixels), kind="stable")
