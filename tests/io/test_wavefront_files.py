import json
import math
from pathlib import Path

import numpy as np
import pytest

from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.presets import preset_names
from rays_vfx.io.wavefront_files import load_wavefront
from rays_vfx.optics.wavefront import Wavefront

PRESETS = ["aberration_free", "astigmatic", "high_hoa", "keratoconus", "myope_3d", "normal_mean", "post_lasik"]


def test_presets_carry_their_source_and_load():
    assert preset_names() == PRESETS
    for name in PRESETS:
        wavefront, description = load_wavefront(name)
        assert wavefront.pupil_diameter_mm > 0 and "preset" in description
    myope, _ = load_wavefront("myope_3d")
    assert myope.power_vector().M == pytest.approx(-3.0, abs=1e-4)


def write(tmp_path, name, content):
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    return path


def test_json_tables_by_nm_ansi_and_noll_agree(tmp_path):
    by_nm = write(
        tmp_path,
        "a.json",
        {
            "ordering": "OSA/ANSI",
            "pupil_diameter_mm": 6,
            "wavelength_nm": 555,
            "units": "um",
            "coefficients": {"2,0": 0.3, "3,-1": 0.1},
        },
    )
    by_j = write(
        tmp_path, "b.json", {"ordering": "OSA/ANSI", "pupil_diameter_mm": 6, "coefficients": {"4": 0.3, "7": 0.1}}
    )
    noll = write(tmp_path, "c.json", {"ordering": "Noll", "pupil_diameter_mm": 6, "coefficients": {"4": 0.3, "7": 0.1}})
    expected = {(2, 0): 0.3, (3, -1): 0.1}
    for path in (by_nm, by_j, noll):
        assert dict(load_wavefront(path)[0].coefficients_um) == expected
    assert load_wavefront(by_nm)[0].wavelength_nm == 555


def test_csv_table(tmp_path):
    path = write(
        tmp_path, "eye.csv", "# pupil_diameter_mm: 5.5\n# ordering: OSA/ANSI\nn,m,coefficient_um\n2,0,0.25\n2,2,-0.1\n"
    )
    wavefront, _ = load_wavefront(path)
    assert dict(wavefront.coefficients_um) == {(2, 0): 0.25, (2, 2): -0.1} and wavefront.pupil_diameter_mm == 5.5


def test_shack_hartmann_spots_are_fitted(tmp_path):
    truth = Wavefront({(2, 0): 0.4, (2, -2): 0.1, (3, 1): -0.08, (4, 0): 0.05}, 6.0)
    c = np.arange(-2.85, 2.9, 0.3)
    x, y = np.meshgrid(c, c)
    keep = np.hypot(x, y) <= 2.85
    x, y = x[keep], y[keep]
    sx, sy = truth.slope(x, y)
    focal_mm = 7.0
    lenslets = np.stack([x, y, sx * focal_mm, sy * focal_mm], axis=1).tolist()  # displacements in µm
    entry = {
        "kind": "shack_hartmann",
        "pupil_diameter_mm": 6.0,
        "lenslet_pitch_mm": 0.3,
        "lenslet_focal_length_mm": focal_mm,
        "max_order": 4,
        "lenslets": lenslets,
    }
    path = write(tmp_path, "sh.json", entry)
    fitted, description = load_wavefront(path)
    for term, value in truth.coefficients_um.items():
        assert fitted.coefficients_um[term] == pytest.approx(value, abs=1e-3)
    assert "Shack-Hartmann fit" in description


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ({"ordering": "Fringe", "pupil_diameter_mm": 6, "coefficients": {}}, "ordering"),
        ({"ordering": "OSA/ANSI", "pupil_diameter_mm": 6, "units": "nm", "coefficients": {}}, "micrometres"),
        ({"ordering": "OSA/ANSI", "coefficients": {"4": 0.1}}, "missing 'pupil_diameter_mm'"),
        ({"ordering": "OSA/ANSI", "pupil_diameter_mm": 6, "coefficients": {"4": "NaN"}}, "is nan"),
        ({"ordering": "OSA/ANSI", "pupil_diameter_mm": 6, "coefficients": {"2,1": 0.1}}, "invalid Zernike"),
        (
            {
                "kind": "shack_hartmann",
                "pupil_diameter_mm": 6,
                "lenslet_focal_length_mm": 7,
                "lenslets": [[0, 0, 1, 1], [1, 0, 1, 1]],
            },
            "lenslets give",
        ),
        ("{not json", "not a JSON wavefront"),
    ],
)
def test_bad_wavefront_files_name_the_problem(tmp_path, content, message):
    path = write(tmp_path, "bad.json", content)
    with pytest.raises(InputError, match=message) as info:
        load_wavefront(path)
    assert "bad.json" in str(info.value)


def test_missing_file_and_unknown_preset(tmp_path):
    with pytest.raises(MissingFileError, match="not a preset"):
        load_wavefront(tmp_path / "nope.json")
    assert math.isfinite(load_wavefront("keratoconus")[0].rms_um())


#: What a shipped preset's licence may be: any use allowed.
FREE_LICENCES = ("synthetic (rays_vfx, Apache-2.0)", "facts from a published table", "BSD-2-Clause")


def test_every_shipped_preset_may_be_used_for_anything():
    """The package ships only presets whose source allows any use; the Indiana Aberration Study's eyes (research
    use) are an optional data set in the repository, not in the package."""
    from rays_vfx.io.presets import presets

    for name, entry in presets().items():
        assert entry.get("licence", "").startswith(FREE_LICENCES), name
        assert "IASstats" not in entry["source"] and "VirtualEyes" not in entry["source"], name


def test_the_synthetic_astigmat_has_its_refraction_and_the_high_hoa_eye_twice_the_higher_orders():
    from rays_vfx.optics.prescription import sphero_cylinder

    astigmatic, _ = load_wavefront("astigmatic")
    sphere, cylinder, axis = sphero_cylinder(astigmatic.power_vector())
    assert (sphere, cylinder) == pytest.approx((0.0, -1.5), abs=1e-5) and axis % 180 == pytest.approx(0, abs=1e-6)
    normal, _ = load_wavefront("normal_mean")
    high, _ = load_wavefront("high_hoa")

    def higher_rms(wavefront) -> float:
        return math.sqrt(sum(c**2 for (n, _), c in wavefront.coefficients_um.items() if n >= 3))

    assert higher_rms(high) == pytest.approx(2 * higher_rms(normal), rel=1e-6)
    assert high.power_vector() == normal.power_vector()
    assert higher_rms(astigmatic) == pytest.approx(higher_rms(normal), rel=1e-6)


@pytest.mark.parametrize("name", ["normal_mean", "astigmatic", "high_hoa"])
def test_the_optional_indiana_eyes_say_their_terms_whenever_they_are_read(name, caplog):
    path = Path(__file__).parents[2] / "eye_data" / "indiana_aberration_study" / f"{name}.json"
    with caplog.at_level("WARNING"):
        wavefront, _ = load_wavefront(path)
    assert "scientific research purposes" in caplog.text and str(path) in caplog.text
    assert wavefront.pupil_diameter_mm == 6.0 and len(wavefront.coefficients_um) > 20
