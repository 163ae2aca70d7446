"""MPEG-4 FAPs: the FAP table, FAPU, the thesis's estimators and the FAP file formats."""

from worker.fap.compute import FapOptions, compute_faps
from worker.fap.formats import (
    read_fap,
    read_fap_any,
    read_fap_csv,
    write_fap,
    write_fap_any,
    write_fap_csv,
)
from worker.fap.stream import N_FAPS, FapStream
from worker.fap.table import FAP_TABLE, VISPRO_FAPS, table_as_json

__all__ = [
    "FAP_TABLE",
    "N_FAPS",
    "VISPRO_FAPS",
    "FapOptions",
    "FapStream",
    "compute_faps",
    "read_fap",
    "read_fap_any",
    "read_fap_csv",
    "table_as_json",
    "write_fap",
    "write_fap_any",
    "write_fap_csv",
]
