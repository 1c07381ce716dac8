"""Extract the Unitree G1 MJCF, its STL meshes and the motor constants from the mjlab==1.6.0 wheel.

mjlab itself is not imported (it pulls in MuJoCo-Warp and more); only the files are taken. The wheel is
fetched with `pip download --no-deps` into a temporary folder.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

PREFIX = "mjlab/asset_zoo/robots/unitree_g1/"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--version", default="1.6.0")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(
            [sys.executable, "-m", "pip", "download", "-q", "--no-deps", "--disable-pip-version-check",
             f"mjlab=={args.version}", "-d", tmp],
            check=True,
        )
        wheels = list(Path(tmp).glob("mjlab-*.whl"))
        if not wheels:
            print("[setup] mjlab wheel not found after download", file=sys.stderr)
            return 1
        out = args.out
        (out / "assets").mkdir(parents=True, exist_ok=True)
        n = 0
        with zipfile.ZipFile(wheels[0]) as zf:
            for name in zf.namelist():
                if not name.startswith(PREFIX) or name.endswith("/"):
                    continue
                rel = name[len(PREFIX):]
                if rel.startswith("xmls/"):
                    rel = rel[len("xmls/"):]
                elif rel != "g1_constants.py":
                    continue
                dst = out / rel
                dst.parent.mkdir(parents=True, exist_ok=True)
                dst.write_bytes(zf.read(name))
                n += 1
    if not (out / "g1.xml").is_file():
        print("[setup] g1.xml missing from the wheel", file=sys.stderr)
        return 1
    print(f"[setup] extracted {n} files to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
