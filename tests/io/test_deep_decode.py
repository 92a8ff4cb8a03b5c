"""Bulk deep decoding against the OpenEXR library's own reader (the binding), on files the library wrote: every
layout the library writes for deep data (scanline and tiled, uncompressed, RLE and ZIPS; it refuses ZIP and the
rest for deep), offset data windows, half, float and uint channels, with and without ZBack, samples in any
depth order; a layout the decoder does not take falls back with one log line; damage, and files mutated at
random, are errors naming the file, never a crash, a hang or a wrong frame."""

import numpy as np
import OpenEXR
import pytest

from rays_vfx.errors import InputError
from rays_vfx.io.deep import _binding_samples, read_deep
from rays_vfx.io.deep_decode import NotDecoded, read_deep_samples

CHANNELS = {"R": np.float16, "G": np.float16, "B": np.float16, "A": np.float16, "Z": np.float32, "id": np.uint32}


def _write(path, *, compression, tile_px=None, window=((3, -2), (31, 34)), seed=0, most=4, channels=CHANNELS):
    """A random deep file written by the OpenEXR library: 0..most samples per pixel over ``window``, each pixel's
    samples in random depth order."""
    (x0, y0), (x1, y1) = window
    height, width = y1 - y0 + 1, x1 - x0 + 1
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, most + 1, (height, width))
    cells = {name: np.empty((height, width), dtype=object) for name in channels}
    for y in range(height):
        for x in range(width):
            for name, dtype in channels.items():
                values = rng.random(counts[y, x]) * (1000 if dtype is np.uint32 else 1)
                cells[name][y, x] = values.astype(dtype)
    header = {"compression": compression, "type": OpenEXR.deepscanline, "dataWindow": window, "displayWindow": window}
    if tile_px:
        tiles = OpenEXR.TileDescription()
        tiles.xSize, tiles.ySize = tile_px
        header |= {"type": OpenEXR.deeptile, "tiles": tiles}
    OpenEXR.File(header, cells).write(str(path))
    return path


COMPRESSIONS = [OpenEXR.NO_COMPRESSION, OpenEXR.RLE_COMPRESSION, OpenEXR.ZIPS_COMPRESSION]
WITH_ZBACK = CHANNELS | {"ZBack": np.float32}


@pytest.mark.parametrize("compression", COMPRESSIONS)
@pytest.mark.parametrize("tile_px", [None, (8, 8), (16, 5)])
@pytest.mark.parametrize("channels", [CHANNELS, WITH_ZBACK], ids=["no-zback", "zback"])
def test_samples_match_the_openexr_library(tmp_path, compression, tile_px, channels):
    path = _write(tmp_path / "deep.exr", compression=compression, tile_px=tile_px, channels=channels)
    names = list(channels)
    counts, columns = read_deep_samples(path, names, 10**6)
    expected_counts, expected = _binding_samples(path, names)
    assert counts.shape == (37, 29) and counts.sum() > 1000
    np.testing.assert_array_equal(counts, expected_counts)
    for name, ours, theirs in zip(names, columns, expected, strict=True):
        assert ours.dtype == np.float32, name
        np.testing.assert_array_equal(ours, theirs, err_msg=name)


def test_the_library_writes_no_other_compression_for_deep_data(tmp_path):
    for refused in (OpenEXR.ZIP_COMPRESSION, OpenEXR.PIZ_COMPRESSION, OpenEXR.B44_COMPRESSION):
        with pytest.raises(Exception, match="not valid for deep"):
            _write(tmp_path / "other.exr", compression=refused)


def _multi_part(path, single):
    """The deep file ``single`` as the first of two parts (a view each), as a stereo deep render writes them."""
    (part,) = OpenEXR.File(str(single), separate_channels=True).parts
    kept = ("compression", "type", "dataWindow", "displayWindow", "tiles")
    header = {k: v for k, v in part.header.items() if k in kept}
    channels = {name: channel.pixels for name, channel in part.channels.items()}
    parts = [OpenEXR.Part(header | {"view": view}, channels, f"deep_{view}") for view in ("left", "right")]
    OpenEXR.File(parts).write(str(path))
    return path


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_each_part_of_a_multi_part_deep_file_matches_the_library(tmp_path, compression):
    single = _write(tmp_path / "single.exr", compression=compression, tile_px=(8, 8), channels=WITH_ZBACK)
    multi = _multi_part(tmp_path / "multi.exr", single)
    names = list(WITH_ZBACK)
    for part in (0, 1):
        counts, columns = read_deep_samples(multi, names, 10**6, part)
        expected_counts, expected = _binding_samples(multi, names, part)
        np.testing.assert_array_equal(counts, expected_counts)
        for ours, theirs in zip(columns, expected, strict=True):
            np.testing.assert_array_equal(ours, theirs)


def test_a_layout_the_decoder_does_not_take_falls_back_with_one_log_line(tmp_path, caplog):
    cells = {n: np.empty((16, 16), dtype=object) for n in ("R", "G", "B", "A", "Z")}
    for channel in cells.values():
        for y in range(16):
            for x in range(16):
                channel[y, x] = np.full(1 + (x + y) % 2, 0.5 + 0.01 * x, np.float32)
    tiles = OpenEXR.TileDescription()
    tiles.xSize = tiles.ySize = 8
    tiles.mode = OpenEXR.MIPMAP_LEVELS
    path = tmp_path / "mip.exr"
    OpenEXR.File({"type": OpenEXR.deeptile, "compression": OpenEXR.ZIPS_COMPRESSION, "tiles": tiles}, cells).write(
        str(path)
    )
    with pytest.raises(NotDecoded, match="mip"):
        read_deep_samples(path, ["R"], 10**6)
    with caplog.at_level("WARNING", logger="rays_vfx"):
        frame = read_deep(path)
    (line,) = [r.getMessage() for r in caplog.records if "binding" in r.getMessage()]
    assert "mip.exr: mip- or rip-mapped deep tiles: read through the OpenEXR binding" in line
    assert len(frame.z) == sum(1 + (x + y) % 2 for y in range(16) for x in range(16))


@pytest.mark.parametrize("where", ["table", "samples", "header", "end"])
def test_damage_is_an_error_naming_the_file(tmp_path, where):
    path = _write(tmp_path / "deep.exr", compression=OpenEXR.ZIPS_COMPRESSION)
    data = bytearray(path.read_bytes())
    if where == "end":
        data = data[: len(data) * 2 // 3]
    else:
        at = {"header": 40, "table": len(data) // 2, "samples": len(data) // 2 + 60}[where]
        data[at : at + 16] = bytes(16) if where == "header" else bytes(b ^ 0x5A for b in data[at : at + 16])
    damaged = tmp_path / "damaged.exr"
    damaged.write_bytes(bytes(data))
    with pytest.raises(InputError, match="damaged.exr"):
        read_deep_samples(damaged, list(CHANNELS), 10**6)


def test_a_chunk_over_the_sample_limit_is_refused_before_it_is_inflated(tmp_path):
    path = _write(tmp_path / "deep.exr", compression=OpenEXR.ZIPS_COMPRESSION, most=8)
    with pytest.raises(InputError, match="RAYS_MAX_DEEP_SAMPLES"):
        read_deep_samples(path, ["R"], 10)


def _mutations(data: bytes, seed: int) -> bytes:
    """``data`` damaged as a fuzzer would: bytes flipped, a block zeroed, copied over, cut or inserted."""
    rng = np.random.default_rng(seed)
    out = bytearray(data)
    for _ in range(int(rng.integers(1, 6))):
        kind, at = int(rng.integers(0, 5)), int(rng.integers(0, len(out)))
        size = int(rng.integers(1, 64))
        if kind == 0:
            out[at] ^= 1 << int(rng.integers(0, 8))
        elif kind == 1:
            out[at : at + size] = bytes(len(out[at : at + size]))
        elif kind == 2:
            source = int(rng.integers(0, len(out)))
            out[at : at + size] = out[source : source + size]
        elif kind == 3:
            del out[at:]
            out += bytes(rng.integers(0, 256, int(rng.integers(0, 16)), dtype=np.uint8))
        else:
            out[at:at] = bytes(rng.integers(0, 256, size, dtype=np.uint8))
    return bytes(out)


@pytest.mark.parametrize("compression", COMPRESSIONS)
@pytest.mark.parametrize("layout", ["scanline", "tiled", "multi-part"])
def test_mutated_files_of_every_layout_are_read_right_or_refused_in_one_error(tmp_path, compression, layout):
    """Files of each layout mutated at random (the header, offset tables, counts and sample blocks alike): each is
    read as a frame of finite, consistent samples (every view of a multi-part one) or refused with an InputError
    naming it, within time."""
    import time

    from rays_vfx.io.deep import read_deep_views

    good = _write(
        tmp_path / "good.exr",
        compression=compression,
        tile_px=(8, 8) if layout == "tiled" else None,
        most=3,
        window=((0, 0), (23, 17)),
        channels=WITH_ZBACK,
    )
    if layout == "multi-part":
        good = _multi_part(tmp_path / "good_multi.exr", good)
    data = good.read_bytes()
    refused = 0
    for seed in range(40):
        mutated = tmp_path / f"mutated{seed}.exr"
        mutated.write_bytes(_mutations(data, seed))
        start = time.perf_counter()
        try:
            frames = read_deep_views(mutated)
        except InputError as error:
            assert str(mutated) in str(error) and "\n" not in str(error)
            refused += 1
        else:
            for frame in frames.values():
                assert len(frame.pixel) == len(frame.z) == len(frame.rgba) == len(frame.zback)
                assert np.isfinite(frame.rgba).all() and (frame.pixel < frame.height * frame.width).all()
        assert time.perf_counter() - start < 10, seed
    assert refused >= 10  # the mutations reach the decoder's checks
