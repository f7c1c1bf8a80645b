"""What the bake operator hands the backend, checked with a stand-in ``pipeline``.

The stand-in records the job preset and the height image the operator wrote,
so the preset schema, the (rows, columns) order and the bottom-up flip of
Blender images are checked without the real (slow) bake.
"""

import tomllib
import types

import bpy
import numpy as np
import OpenImageIO as oiio
import pytest


@pytest.fixture
def fake_pipeline(source_addon, monkeypatch):
    """Replace the backend the bake operators call (``precompute.bake``) by a recorder; ``fail`` makes it raise."""
    from loomlight.addon.ops import bake
    from loomlight.precompute.core import errors

    calls = []
    state = types.SimpleNamespace(calls=calls, fail=None)

    def bake_preset(preset, out, *, force=False, progress=None):
        preset_text = open(preset, encoding="utf-8").read()
        data = tomllib.loads(preset_text)
        image = oiio.ImageBuf(data["heightfield"]["image"]["file"])
        pixels = image.get_pixels(oiio.FLOAT)
        calls.append(dict(preset=data, heights=pixels, nchannels=image.spec().nchannels,
                          channel_names=tuple(image.spec().channelnames), out=out, force=force))
        progress(0.5, "half way")
        if state.fail is not None:
            raise state.fail(errors)
        out.mkdir(exist_ok=True)
        (out / "bundle.json").write_text("{}")
        progress(1.0, "done")
        return out

    monkeypatch.setattr(bake, "pipeline", types.SimpleNamespace(bake_preset=bake_preset))
    return state


def ramp_image(width=16, height=8):
    """Heights ``row + column / 100`` with row 0 at the BOTTOM (Blender's order)."""
    image = bpy.data.images.new("ramp", width, height, float_buffer=True)
    heights = np.arange(height, dtype=np.float32)[:, None] + np.arange(width, dtype=np.float32)[None, :] / 100
    pixels = np.zeros((height, width, 4), dtype=np.float32)
    pixels[..., 0] = heights
    pixels[..., 1] = -1.0  # other channels are ignored
    pixels[..., 3] = 1.0
    image.pixels.foreach_set(pixels.ravel())
    return image, heights


def test_datablock_bake_writes_preset_and_flipped_heights(fake_pipeline, tmp_path, private_tmp):
    _image, heights = ramp_image()
    out = tmp_path / "ramp.loom"
    result = bpy.ops.loomlight.bake_heightfield(
        image="ramp", output=str(out), extent=(2.0, 1.0), height_scale=0.25, periodic=False, directions=16, bounces=1,
    )
    assert result == {'FINISHED'}
    assert (out / "bundle.json").exists()
    (call,) = fake_pipeline.calls
    preset = call["preset"]
    assert preset["schema"] == 1 and preset["name"] == "ramp"  # named after the image
    hf = preset["heightfield"]
    assert hf["generator"] == "image"
    assert hf["resolution"] == [8, 16]  # rows, columns
    assert hf["extent"] == [2.0, 1.0]
    assert hf["periodic"] is False
    assert hf["image"]["height_scale"] == 0.25
    assert preset["materials"] == [dict(name="default", albedo=[0.8, 0.8, 0.8], specular=0.0, exponent=20.0, lobe="phong")]
    assert preset["bake"] == {"directions": 16, "bounces": 1}
    assert call["nchannels"] == 1 and call["channel_names"] == ("Y",)
    # The EXR's first scanline is the image's top row, i.e. Blender's last.
    np.testing.assert_array_equal(call["heights"][..., 0], heights[::-1])
    assert call["out"] == out and call["force"] is False
    assert list(private_tmp.iterdir()) == [], "job directory left behind"


def test_file_bake_passes_the_file(fake_pipeline, tmp_path, private_tmp):
    source = tmp_path / "h.exr"
    buf = oiio.ImageBuf(oiio.ImageSpec(5, 3, 1, "float"))
    buf.set_pixels(oiio.ROI(0, 5, 0, 3, 0, 1, 0, 1), np.full((3, 5, 1), 0.5, dtype=np.float32))
    assert buf.write(str(source))
    out = tmp_path / "file.loom"
    assert bpy.ops.loomlight.bake_heightfield(filepath=str(source), output=str(out)) == {'FINISHED'}
    (call,) = fake_pipeline.calls
    assert call["preset"]["heightfield"]["image"]["file"] == str(source)
    assert call["preset"]["heightfield"]["resolution"] == [3, 5]
    assert call["preset"]["bake"] == {"directions": 128, "bounces": 2}


def test_overwrite_forces(fake_pipeline, tmp_path, private_tmp):
    ramp_image()
    out = tmp_path / "ramp.loom"
    out.mkdir()
    assert bpy.ops.loomlight.bake_heightfield(image="ramp", output=str(out), overwrite=True) == {'FINISHED'}
    assert fake_pipeline.calls[0]["force"] is True


@pytest.mark.parametrize("error", ["CancelledError", "InputError"])
def test_backend_error_is_reported(fake_pipeline, tmp_path, private_tmp, error):
    ramp_image()
    fake_pipeline.fail = lambda errors: getattr(errors, error)(f"stand-in {error}")
    out = tmp_path / "ramp.loom"
    with pytest.raises(RuntimeError, match=f"stand-in {error}") as info:
        bpy.ops.loomlight.bake_heightfield(image="ramp", output=str(out))
    assert "Traceback" not in str(info.value)
    assert not out.exists()
    assert list(private_tmp.iterdir()) == []
