"""Shared fixtures: the benchmark's data as the package ships it.

``records_dir`` is a folder holding the shipped records written out in the benchmark's
own text format (so ``--records DIR`` is exercised everywhere); ``SOURCE`` is the
benchmark's source folder (``../shared/benchmark``), used only by the check that the
shipped copy equals it (which skips when the folder is absent).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
if "MR_ISOLATION_CACHE" not in os.environ:  # normaliser cache: one per session, not ~/.cache
    import atexit
    import shutil
    import tempfile

    _CACHE = tempfile.mkdtemp(prefix="mr-isolation-test-cache-")
    os.environ["MR_ISOLATION_CACHE"] = _CACHE
    atexit.register(shutil.rmtree, _CACHE, True)

SOURCE = Path(__file__).resolve().parents[2] / "shared" / "benchmark"
BENCH_NAMES = ("Newhall", "Sylmar", "El Centro", "Rinaldi", "Kobe", "Ji-Ji", "Erzinkan")


def write_benchmark_folder(folder: Path) -> Path:
    """The shipped records as the benchmark's seven text files (cm/s², exact float64)."""
    from mr_isolation_env.ground_motions import BENCHMARK_RECORDS, load_suite

    folder.mkdir(parents=True, exist_ok=True)
    for entry, rec in zip(BENCHMARK_RECORDS, load_suite("benchmark")):
        cols = np.column_stack([rec.fn, rec.fp]) * 100.0  # m/s² -> cm/s²
        header = "".join(f"%{line}\n" for line in rec.metadata["header"].split("\n"))
        body = "\n".join(f"{a!r}\t{b!r}" for a, b in cols.tolist())
        (folder / entry.filename).write_text(header + body + "\n")
    return folder


@pytest.fixture(scope="session")
def records_dir(tmp_path_factory) -> Path:
    return write_benchmark_folder(tmp_path_factory.mktemp("benchmark") / "records")


@pytest.fixture(scope="session")
def exact_structure():
    from mr_isolation_env.plant.building import benchmark_superstructure

    return benchmark_superstructure()


@pytest.fixture(scope="session")
def exact_model(exact_structure):
    from mr_isolation_env.plant.model import BuildingModel

    return BuildingModel(superstructure=exact_structure)


@pytest.fixture(scope="session")
def bench_ground(records_dir):
    """ground(name, orientation) -> (N, 2) m/s² from the benchmark files."""
    from mr_isolation_env.ground_motions import get_record

    def ground(name: str, orientation: str = "FP-x/FN-y") -> np.ndarray:
        return np.ascontiguousarray(get_record(name, "benchmark", records_dir).components(orientation))

    return ground


@pytest.fixture()
def restore_threads():
    """Put the compiled kernels' thread setting back after a test that changes it."""
    import numba

    from mr_isolation_env import compiled

    yield
    compiled.set_threads(None)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
