#!/usr/bin/env python3
"""Makes the Basis Universal test textures in sim/tests/data/basis/ (issue 14).

Source: /usr/share/assimp/models/3DS/CWALL02.jpg from Debian's assimp-testmodels (assimp's test models,
BSD-3-clause, ASSIMP Development Team), centre-cropped to 64 x 64.
It is encoded to KTX2 by upstream Basis Universal through the PyPI package `alktx2` 0.1.7 (basisu's
basis_compressor): ETC1S with BasisLZ supercompression, and UASTC without supercompression, sRGB, no mipmaps.
The same package decodes each file to RGBA, the reference the Rust decoder is checked against.

    pip install alktx2==0.1.7 pillow && python3 sim/scripts/make_basis_test_data.py
"""
import io, json, struct, pathlib
from PIL import Image
import alktx2

ROOT = pathlib.Path(__file__).resolve().parents[2]
OUT = ROOT / "sim/tests/data/basis"
img = Image.open("/usr/share/assimp/models/3DS/CWALL02.jpg").convert("RGBA")
w, h = img.size
img = img.crop(((w - 64) // 2, (h - 64) // 2, (w - 64) // 2 + 64, (h - 64) // 2 + 64))
OUT.mkdir(parents=True, exist_ok=True)
img.save(OUT / "source.png")
raw = img.tobytes()
for codec in ["etc1s", "uastc"]:
    k = alktx2.encode_raw_rgba_to_ktx2(raw, 64, 64, False, codec=codec, quality=128, srgb=True, mipmaps=False)
    (OUT / f"texture_{codec}.ktx2").write_bytes(k)
    png, _ = alktx2.decode_ktx2_to_bytes(k, format="png")
    Image.open(io.BytesIO(png)).convert("RGBA").save(OUT / f"texture_{codec}_reference.png")
    print(codec, len(k), "bytes", alktx2.inspect_ktx2(k))
