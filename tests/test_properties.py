"""Property-based tests of the parsers (hypothesis): for any input, a result or a rays_vfx error, nothing else."""

import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rays_vfx.errors import RaysError
from rays_vfx.io.exr import ExrPart
from rays_vfx.io.layout import detect_layout
from rays_vfx.io.sequence import frame_path, parse_frames
from rays_vfx.io.wavefront_files import load_wavefront
from rays_vfx.optics.zernike import ansi_from_nm, nm_from_ansi, nm_from_noll, noll_from_nm

FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@FAST
@given(st.integers(-5000, 5000), st.integers(0, 300), st.integers(1, 20))
def test_frame_ranges_match_python_ranges(start, length, step):
    assert parse_frames(f"{start}-{start + length}x{step}") == list(range(start, start + length + 1, step))


@FAST
@given(st.text(max_size=30))
def test_any_frame_range_text_parses_or_is_a_clear_error(text):
    try:
        frames = parse_frames(text)
    except RaysError:
        return
    assert frames and all(isinstance(f, int) for f in frames)


@FAST
@given(st.integers(0, 10_000), st.sampled_from(["out.####.exr", "out.%04d.exr", "out.$F4.exr", "still.exr"]))
def test_frame_patterns(frame, pattern):
    name = frame_path(pattern, frame).name
    assert name == "still.exr" if pattern == "still.exr" else name == f"out.{frame:04d}.exr"


@FAST
@given(st.integers(0, 5000))
def test_zernike_indices_round_trip(j):
    n, m = nm_from_ansi(j)
    assert ansi_from_nm(n, m) == j and abs(m) <= n and (n - m) % 2 == 0
    assert noll_from_nm(*nm_from_noll(j + 1)) == j + 1


JSON = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=12), children, max_size=5),
    max_leaves=12,
)
KEYS = st.sampled_from(
    [
        "ordering",
        "pupil_diameter_mm",
        "wavelength_nm",
        "units",
        "coefficients",
        "kind",
        "lenslets",
        "lenslet_focal_length_mm",
        "max_order",
        "slopes_mrad",
    ]
)


@FAST
@given(st.dictionaries(KEYS, JSON, max_size=6) | JSON)
def test_any_wavefront_json_loads_or_is_a_clear_error(tmp_path_factory, entry):
    path = Path(tmp_path_factory.mktemp("wf")) / "eye.json"
    path.write_text(json.dumps(entry))
    try:
        wavefront, _ = load_wavefront(path)
    except RaysError as error:
        assert str(path) in str(error)
        return
    assert wavefront.pupil_diameter_mm > 0


class _Spec:
    def __init__(self, names):
        self.channelnames = names
        self.width = self.height = 4


@FAST
@given(
    st.lists(
        st.lists(
            st.sampled_from(
                [
                    "R",
                    "G",
                    "B",
                    "A",
                    "Z",
                    "depth.Z",
                    "rgba.red",
                    "rgba.green",
                    "rgba.blue",
                    "V.Combined.R",
                    "V.Combined.G",
                    "V.Combined.B",
                    "V.Depth.Z",
                    "N.X",
                    "x",
                ]
            ),
            max_size=8,
            unique=True,
        ),
        min_size=1,
        max_size=3,
    )
)
def test_any_channel_set_is_detected_or_refused(channel_sets):
    parts = [ExrPart(index=i, name=f"p{i}", spec=_Spec(tuple(names))) for i, names in enumerate(channel_sets)]
    try:
        layout = detect_layout(parts, Path("x.exr"))
    except RaysError as error:
        assert "x.exr" in str(error)
        return
    names = [parts[c.part].channel_names[c.channel] for c in layout.color]
    assert len(names) == 3 and layout.depth.name in parts[layout.depth.part].channel_names


def test_hypothesis_is_really_exercising(tmp_path):
    with pytest.raises(RaysError):
        parse_frames("not a range")
