"""Shared fixtures: the benchmark validation data in ../shared/benchmark (skip when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

BENCHMARK = Path(__file__).resolve().parents[2] / "shared" / "benchmark"
RECORDS = BENCHMARK / "records"
STRUC = BENCHMARK / "structure" / "STRUC.mat"
BENCH_NAMES = ("Newhall", "Sylmar", "El Centro", "Rinaldi", "Kobe", "Ji-Ji", "Erzinkan")


def _need(path: Path) -> None:
    if not path.exists():
        pytest.skip(f"benchmark validation data not found at {path}")


@pytest.fixture(scope="session")
def records_dir() -> Path:
    _need(RECORDS)
    return RECORDS


@pytest.fixture(scope="session")
def exact_structure():
    _need(STRUC)
    from mr_isolation_env.plant.building import load_superstructure

    return load_superstructure(STRUC)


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
