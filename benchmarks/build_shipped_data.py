"""Rebuild the package's shipped benchmark data from the benchmark's source files.

    python benchmarks/build_shipped_data.py [../shared/benchmark]

writes ``mr_isolation_env/data/benchmark_structure.npz`` (fields ``M, K, C, m, R, dh, H``
of ``STRUC.mat``, float64, the same units: t, kN/m, kN·s/m, m) and
``mr_isolation_env/data/benchmark_records.npz`` (per record file stem: the two columns
as float64 in the file's cm/s², and its ``%`` comment lines). Values are stored exactly
(float64 of the parsed text); ``tests/test_shipped_data.py`` checks them against the
source folder. Provenance and licence: ``mr_isolation_env/data/NOTICE``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import scipy.io

from mr_isolation_env.ground_motions.readers import read_benchmark_columns

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "mr_isolation_env" / "data"


def main(source: Path) -> None:
    s = scipy.io.loadmat(source / "structure" / "STRUC.mat", squeeze_me=True,
                         struct_as_record=False)["STRUC"]
    fields = {k: np.asarray(getattr(s, k), dtype=np.float64) for k in ("M", "K", "C", "m", "R", "dh", "H")}
    np.savez_compressed(OUT / "benchmark_structure.npz", **fields)
    arrays = {}
    for path in sorted((source / "records").glob("*.txt")):
        values, comments = read_benchmark_columns(path)
        arrays[path.stem] = values
        arrays[path.stem + "__header"] = np.array("\n".join(comments))
    np.savez_compressed(OUT / "benchmark_records.npz", **arrays)
    for p in sorted(OUT.glob("*.npz")):
        print(f"{p.relative_to(ROOT)}: {p.stat().st_size / 1024:.0f} KiB")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parent / "shared" / "benchmark")
