import math

import numpy as np
import OpenImageIO as oiio
import pytest

from rays_vfx.dpsf import eye_bank
from rays_vfx.dpsf.bank_file import read_bank, write_bank
from rays_vfx.dpsf.thin_lens import thin_lens_bank
from rays_vfx.errors import InputError
from rays_vfx.optics.eye import Eye, pixel_pitch_rad
from rays_vfx.optics.lens import ThinLens
from tests.dpsf.eye_fixtures import ABERRATED


@pytest.mark.parametrize("wavelengths", [[550.0], [450.0, 550.0, 610.0]])
def test_eye_bank_round_trips_through_a_multi_part_exr(tmp_path, wavelengths):
    eye = Eye(ABERRATED, 5.0, 2.0)
    pitch = pixel_pitch_rad(46.0, 640)
    bank = eye_bank(eye, np.arange(0.0, 1.51, 0.25), pitch, wavelengths, method="wave")
    path = tmp_path / "bank.exr"
    write_bank(bank, path)
    back = read_bank(path)
    assert np.allclose(back.diopters, bank.diopters) and back.method == "wave"
    assert back.focus_diopters == pytest.approx(0.5)
    assert back.pixel_pitch_rad == pytest.approx(pitch) and back.pupil_diameter_mm == pytest.approx(5.0)
    for a, b in zip(bank.kernels, back.kernels, strict=True):
        assert a.shape == b.shape and np.allclose(a, b)
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    assert spec.getattribute("rays:defocusDiopters") == pytest.approx(-0.5)
    assert spec.getattribute("rays:pixelPitchArcmin") == pytest.approx(pitch * 180 * 60 / math.pi)
    assert spec.getattribute("rays:pupilDiameterMm") == pytest.approx(5.0)
    assert spec.getattribute("rays:method") == "wave"
    inp.close()


def test_lens_bank_round_trips_and_unknown_files_are_refused(tmp_path, write_exr):
    bank = thin_lens_bank(ThinLens(50, 2.0, 3.0, 36, blades=5), 640, np.array([0.1, 0.2, 0.3, 0.4]))
    write_bank(bank, tmp_path / "lens.exr")
    back = read_bank(tmp_path / "lens.exr")
    assert back.method == "thin_lens" and back.focus_diopters == pytest.approx(bank.focus_diopters, abs=1e-6)
    np.testing.assert_allclose(back.diopters, bank.diopters, rtol=1e-6)
    for ours, theirs in zip(bank.kernels, back.kernels, strict=True):  # every kernel, as float32, to the bit
        np.testing.assert_array_equal(theirs, ours.astype(np.float32))
    plain = write_exr("plain.exr", {"R": np.zeros((4, 4)), "G": np.zeros((4, 4)), "B": np.zeros((4, 4))})
    with pytest.raises(InputError, match="not a DPSF bank"):
        read_bank(plain)


def test_unknown_method_is_refused():
    with pytest.raises(InputError, match="method must be one of"):
        eye_bank(Eye(ABERRATED, 5.0, 2.0), np.array([0.5]), 1e-3, [550.0], method="magic")
