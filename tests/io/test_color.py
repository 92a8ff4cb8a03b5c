import numpy as np
import OpenImageIO as oiio
import PyOpenColorIO as OCIO
import pytest

from rays_vfx.cli import main
from rays_vfx.errors import InputError, RaysError
from rays_vfx.io.color import BUILTIN_CONFIG, ColorOptions, ColorPipeline
from tests.conftest import rgbaz

LENS = ["--focal-length-mm", "50", "--fstop", "2", "--focus-distance-m", "3"]


def test_defaults_and_environment(monkeypatch):
    monkeypatch.delenv("OCIO", raising=False)
    pipeline = ColorPipeline(ColorOptions(), file_colorspace=None, output_path="out.exr")
    assert pipeline.config_name == BUILTIN_CONFIG and pipeline.working == "ACEScg"
    assert pipeline.to_linear is None and not pipeline.display_referred
    monkeypatch.setenv("OCIO", "ocio://default")
    assert ColorPipeline(ColorOptions(), file_colorspace=None, output_path="o.exr").config_name == "ocio://default"


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (ColorOptions(config="/no/such/config.ocio"), "no such file"),
        (ColorOptions(input_colorspace="Nope"), "input colorspace 'Nope'"),
        (ColorOptions(display="Nope"), "display 'Nope'"),
        (ColorOptions(view="Nope"), "view 'Nope'"),
    ],
)
def test_bad_names_fail_before_any_frame(options, message):
    with pytest.raises(RaysError, match=message):
        ColorPipeline(options, file_colorspace=None, output_path="out.png")


def test_display_encoded_input_is_linearised_before_the_blur():
    pipeline = ColorPipeline(
        ColorOptions(input_colorspace="sRGB Encoded Rec.709 (sRGB)"), file_colorspace=None, output_path="out.exr"
    )
    grey = np.full((2, 2, 4), 0.5, np.float32)
    grey[..., 3] = 1
    linear = pipeline.linearise(grey)
    assert np.allclose(linear[..., :3], 0.2140, atol=2e-3)  # sRGB 0.5 → 0.214 linear; grey stays grey in ACEScg
    assert pipeline.linear_space == "ACEScg"


def test_png_output_is_display_referred_and_exr_is_tagged(write_exr, tmp_path):
    rgba = np.full((24, 32, 4), 0.18, np.float32)
    rgba[..., 3] = 1
    depth = np.full((24, 32), 1.0, np.float32)
    path = write_exr("grey.exr", rgbaz(rgba, depth))
    assert main(["render", str(path), "-o", str(tmp_path / "grey.png"), *LENS]) == 0
    png = oiio.ImageBuf(str(tmp_path / "grey.png"))
    assert png.spec().format == oiio.UINT8
    config = OCIO.Config.CreateFromFile(BUILTIN_CONFIG)
    display = config.getDefaultDisplay()
    # an untagged EXR without chromaticities is linear Rec.709 (the OpenEXR default), not the ACEScg role
    processor = config.getProcessor("lin_rec709", display, config.getDefaultView(display), OCIO.TRANSFORM_DIR_FORWARD)
    expected = np.array([[[0.18, 0.18, 0.18, 1.0]]], np.float32)
    processor.getDefaultCPUProcessor().applyRGBA(expected)
    assert np.allclose(png.get_pixels(oiio.FLOAT)[12, 16, :3], expected[0, 0, :3], atol=1 / 255)
    assert "srgb" in png.spec().getattribute("oiio:ColorSpace").lower()  # the sRGB display's encoding, not linear
    assert main(["render", str(path), "-o", str(tmp_path / "grey_dof.exr"), *LENS]) == 0
    exr = oiio.ImageInput.open(str(tmp_path / "grey_dof.exr"))
    tagged = exr.spec().getattribute("oiio:ColorSpace")  # OpenImageIO may store the interop id
    assert config.getColorSpace(tagged).getName() == "Linear Rec.709 (sRGB)"
    assert exr.spec().getattribute("chromaticities") == pytest.approx((0.64, 0.33, 0.3, 0.6, 0.15, 0.06, 0.3127, 0.329))
    exr.close()


AP1 = (0.713, 0.293, 0.165, 0.830, 0.128, 0.044, 0.32168, 0.33767)


@pytest.mark.parametrize(
    ("attributes", "expected", "rule"),
    [
        ({}, "Linear Rec.709 (sRGB)", "OpenEXR default"),
        ({"chromaticities": AP1}, "ACEScg", "chromaticities"),
        (
            {"chromaticities": (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)},
            "Linear Rec.709 (sRGB)",
            "chromaticities",
        ),
        (
            {"oiio:ColorSpace": "ACEScg", "chromaticities": (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)},
            "ACEScg",
            "colour tag",
        ),
    ],
)
def test_input_colourspace_rules_and_tags_written_back(tmp_path, capsys, attributes, expected, rule):
    from rays_vfx.io.exr import set_attribute

    rgba = np.full((16, 16, 4), 0.18, np.float32)
    rgba[..., 3] = 1
    spec = oiio.ImageSpec(16, 16, 5, oiio.FLOAT)
    spec.channelnames = ("R", "G", "B", "A", "Z")
    for key, value in attributes.items():
        set_attribute(spec, key, value)
    source = tmp_path / "in.exr"
    out = oiio.ImageOutput.create(str(source))
    out.open(str(source), spec)
    out.write_image(np.concatenate([rgba, np.full((16, 16, 1), 2.0, np.float32)], axis=-1))
    out.close()
    assert main(["info", str(source)]) == 0
    info = capsys.readouterr().out
    assert f"colourspace: {expected} (by " in info and rule in info
    assert main(["render", str(source), "-o", str(tmp_path / "out.exr"), *LENS]) == 0
    written = oiio.ImageInput.open(str(tmp_path / "out.exr"))
    config = OCIO.Config.CreateFromFile(BUILTIN_CONFIG)
    assert config.getColorSpace(written.spec().getattribute("oiio:ColorSpace")).getName() == expected
    primaries = AP1 if expected == "ACEScg" else (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)
    assert written.spec().getattribute("chromaticities") == pytest.approx(primaries, abs=1e-6)
    written.close()


def test_unknown_chromaticities_are_refused_naming_them():
    with pytest.raises(InputError, match="chromaticities .* match no linear colourspace"):
        ColorPipeline(ColorOptions(), file_colorspace=None, chromaticities=(0.5,) * 8, output_path="o.exr")
