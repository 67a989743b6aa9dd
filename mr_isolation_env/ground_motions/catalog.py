"""The seven benchmark records: file names, thesis names and metadata (SPEC §5).

The files themselves (two columns, cm/s², dt = 0.005 s, ``%`` comments) are
distributed with the smart base-isolated benchmark (Narasimhan et al. 2006); the
package ships their values (``mr_isolation_env/data``, Apache-2.0, NOTICE beside them).
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BenchmarkEntry", "BENCHMARK_RECORDS", "BENCHMARK_ORDER", "BENCHMARK_DT",
           "entry_for_file", "normalize_name"]

#: Sampling interval of the benchmark's record files, s.
BENCHMARK_DT: float = 0.005


@dataclass(frozen=True)
class BenchmarkEntry:
    """What one benchmark record file holds.

    Attributes:
        name: thesis name.
        filename: the benchmark's file name.
        event: earthquake and year.
        station: recording station.
        component_names: meaning of columns 1 and 2 (column 1 is ``fn``).
        note: anything surprising about the file.
        aliases: other file names accepted for it.
    """

    name: str
    filename: str
    event: str
    station: str
    component_names: tuple[str, str]
    note: str = ""
    aliases: tuple[str, ...] = ()


BENCHMARK_RECORDS: tuple[BenchmarkEntry, ...] = (
    BenchmarkEntry("Newhall", "newhall.txt", "Northridge 1994",
                   "Newhall - LA County Fire Station", ("FN", "FP")),
    BenchmarkEntry("Sylmar", "sylmar.txt", "Northridge 1994",
                   "Sylmar - Olive View", ("FN (360°)", "FP (90°)")),
    BenchmarkEntry("El Centro", "elcentro.txt", "Imperial Valley 1940",
                   "El Centro Array #9", ("FN (180°)", "FP (270°)"),
                   note="the file header says 1979, channel 9, but the data are the "
                        "1940 Imperial Valley El Centro Array #9 record (SPEC §5)"),
    BenchmarkEntry("Rinaldi", "rinaldi.txt", "Northridge 1994",
                   "Rinaldi Receiving Sta", ("FN (228°)", "FP (318°)")),
    BenchmarkEntry("Kobe", "kobe.txt", "Kobe 1995", "JMA",
                   ("FN (JMA N-S)", "FP (JMA E-W)")),
    BenchmarkEntry("Ji-Ji", "jiji.txt", "Chi-Chi 1999", "TCU068",
                   ("N-S (068N)", "E-W (068E)"),
                   note="90 s; the raw data drift when integrated and are used as they "
                        "are, as the benchmark does; column 1 plays 'FN', column 2 'FP'"),
    BenchmarkEntry("Erzinkan", "erzikan.txt", "Erzincan 1992", "Erzincan",
                   ("N-S", "E-W"),
                   note="column 1 plays 'FN', column 2 'FP', as the benchmark does",
                   aliases=("erzinkan.txt", "erzincan.txt")),
)

#: Thesis names in the benchmark's order.
BENCHMARK_ORDER: tuple[str, ...] = tuple(e.name for e in BENCHMARK_RECORDS)


def normalize_name(name: str) -> str:
    """Case-, space-, hyphen- and marker-insensitive key ("Ji-Ji†" -> "jiji")."""
    text = str(name).strip().lower()
    for ch in "*†'\"_- ":
        text = text.replace(ch, "")
    return text


def entry_for_file(filename: str) -> BenchmarkEntry | None:
    """The benchmark entry whose file name (or alias) is ``filename``
    (case-insensitive), or ``None``."""
    key = str(filename).lower()
    for entry in BENCHMARK_RECORDS:
        if key == entry.filename or key in entry.aliases:
            return entry
    return None
