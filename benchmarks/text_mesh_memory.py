"""Peak memory of parsing a text (ASCII PLY) scan with the fitter's reader, per MB of file.

Why `BODYATLAS_MAX_TEXT_MESH_MB` exists: `bodyatlas.worker.meshcheck` refuses text meshes
over it before they are parsed. Each case runs in a fresh process (peak RSS is per process):

    .venv/bin/python benchmarks/text_mesh_memory.py            # prints one line per case
"""

from __future__ import annotations

import resource
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = """
import resource, sys
from bodyatlas.fitting.io import load_scan
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
try:
    load_scan(sys.argv[1])
except ValueError:
    pass  # a degenerate cloud is refused after parsing: the parse is what is measured
print(before, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def random_mesh_ply(path: Path, n: int) -> None:
    import numpy as np
    import trimesh

    rng = np.random.default_rng(0)
    mesh = trimesh.Trimesh(rng.normal(size=(n, 3)) * 300, rng.integers(0, n, size=(2 * n, 3)), process=False)
    path.write_bytes(mesh.export(file_type="ply", encoding="ascii"))


def short_token_ply(path: Path, n: int) -> None:
    with path.open("w") as f:
        f.write(f"ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\n"
                "property float z\nend_header\n")
        f.write("1 2 3\n" * n)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        cases = [("100k vertices + 200k faces, random floats", random_mesh_ply, 100_000),
                 ("400k vertices of short tokens '1 2 3'", short_token_ply, 400_000)]
        for label, make, n in cases:
            path = Path(tmp) / "scan.ply"
            make(path, n)
            out = subprocess.run([sys.executable, "-c", CHILD, str(path)], capture_output=True, text=True, check=True)
            before, after = (int(v) for v in out.stdout.split())
            mb = path.stat().st_size / 1e6
            grown = (after - before) / 1e3  # ru_maxrss is in kB on Linux
            print(f"{label}: file {mb:.1f} MB, peak RSS +{grown:.0f} MB while parsing ({grown / mb:.0f}x the file)")
    print(f"(this process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3:.0f} MB)")


if __name__ == "__main__":
    main()
