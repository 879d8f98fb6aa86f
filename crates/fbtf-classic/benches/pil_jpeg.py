"""JPEG decoding with Pillow (libjpeg-turbo) on one core: the reference of the `jpeg` bench.

    python3 crates/fbtf-classic/benches/pil_jpeg.py BTF.zip|FOLDER [--repeat N]

Reads every `.jpg`/`.jpeg` of a zip or folder into memory first, then decodes each to 8-bit RGB
(`Image.load()`), `--repeat` times (default 3), and prints one line per repeat and a final
`pil <version> libjpeg-turbo <version> images N ms_per_image M` line, the best repeat, which
`cargo bench -p fbtf-classic --bench jpeg -- INPUT --pil PYTHON` reads to put PIL in its table.
Needs only Pillow (`pip install pillow`: its wheels carry libjpeg-turbo).
"""

import io
import os
import sys
import time
import zipfile

from PIL import Image, features


def load(path):
    if os.path.isdir(path):
        out = []
        for root, _, files in os.walk(path):
            for f in sorted(files):
                if f.lower().endswith((".jpg", ".jpeg")):
                    with open(os.path.join(root, f), "rb") as fh:
                        out.append(fh.read())
        return out
    with zipfile.ZipFile(path) as z:
        return [z.read(n) for n in sorted(z.namelist()) if n.lower().endswith((".jpg", ".jpeg"))]


def main():
    args = sys.argv[1:]
    repeat = 3
    if "--repeat" in args:
        k = args.index("--repeat")
        repeat = int(args[k + 1])
        del args[k : k + 2]
    if len(args) != 1:
        sys.exit(__doc__)
    blobs = load(args[0])
    if not blobs:
        sys.exit(f"{args[0]}: no JPEG files")
    best = float("inf")
    for r in range(repeat):
        t = time.perf_counter()
        for b in blobs:
            im = Image.open(io.BytesIO(b))
            if im.mode != "RGB":
                im = im.convert("RGB")
            im.load()
        dt = time.perf_counter() - t
        best = min(best, dt)
        print(f"repeat {r + 1}: {len(blobs)} images in {dt:.3f} s", file=sys.stderr)
    turbo = features.version("libjpeg_turbo") or "none"
    import PIL

    print(
        f"pil {PIL.__version__} libjpeg-turbo {turbo} images {len(blobs)} "
        f"ms_per_image {1000 * best / len(blobs):.4f}"
    )


if __name__ == "__main__":
    main()
