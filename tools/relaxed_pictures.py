"""Side-by-side "parametric vs relaxed" previews of shipped presets → docs/images/NAME-relaxed.png.

Run with the venv's Python from the repository root::

    .venv/bin/python tools/relaxed_pictures.py [--size 256] [--samples 16] [NAME ...]

For each preset (default: denim-twill, jersey-wool) it renders the shipped
preset and a copy with ``relax = true`` and ``section = "ellipse"`` added to
its ``[weave]`` / ``[knit]`` table (plus the extra keys of :data:`EXTRA`)
through ``python -m precompute preview`` (Cycles), then puts the two side by
side with a 6-pixel white gap (OpenImageIO). The relaxation keys the preset
carries itself (denim: tensions, bending, flattening; jersey: loop length,
pressing, flattening) are used as they are.
"""

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import OpenImageIO as oiio

REPO = Path(__file__).resolve().parent.parent
#: Keys added to the relaxed copy besides relax and section (the preset's own keys win).
EXTRA = {}
_GAP = 6


def relaxed_copy(name: str, out: Path) -> Path:
    """A copy of ``presets/NAME.toml`` with the relaxation switched on."""
    text = (REPO / "presets" / f"{name}.toml").read_text()
    table = "[weave]\n" if "[weave]\n" in text else "[knit]\n"
    keys = {"relax": "true", "section": '"ellipse"'}
    keys.update({k: repr(v) for k, v in EXTRA.get(name, {}).items() if f"\n{k} =" not in text})
    lines = "".join(f"{k} = {v}\n" for k, v in keys.items())
    path = out / f"{name}.toml"
    path.write_text(text.replace(table, table + lines, 1))
    return path


def preview(preset, png: Path, size: int, samples: int) -> None:
    subprocess.run([sys.executable, "-m", "precompute", "preview", str(preset), "--out", str(png), "--size",
                    str(size), "--samples", str(samples), "--force"], cwd=REPO, check=True)


def side_by_side(left: Path, right: Path, out: Path) -> None:
    a, b = oiio.ImageBuf(str(left)), oiio.ImageBuf(str(right))
    w, h = a.spec().width, a.spec().height
    spec = oiio.ImageSpec(2 * w + _GAP, h, 3, oiio.UINT8)
    canvas = oiio.ImageBuf(spec)
    oiio.ImageBufAlgo.fill(canvas, (1.0, 1.0, 1.0))
    oiio.ImageBufAlgo.paste(canvas, 0, 0, 0, 0, a)
    oiio.ImageBufAlgo.paste(canvas, w + _GAP, 0, 0, 0, b)
    if not canvas.write(str(out)):
        raise SystemExit(f"could not write {out}: {canvas.geterror()}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", default=["denim-twill", "jersey-wool"])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--samples", type=int, default=16)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="loomlight-relaxed-") as tmp:
        tmp = Path(tmp)
        for name in args.names:
            preview(name, tmp / "parametric.png", args.size, args.samples)
            preview(relaxed_copy(name, tmp), tmp / "relaxed.png", args.size, args.samples)
            side_by_side(tmp / "parametric.png", tmp / "relaxed.png", REPO / "docs" / "images" / f"{name}-relaxed.png")
            print(f"wrote docs/images/{name}-relaxed.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
