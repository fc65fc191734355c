"""Where batch results go: arrays in memory, or a file written chunk by chunk.

:class:`MemorySink` fills preallocated arrays. :class:`FileSink` streams: every column is a
raw file in a temporary folder beside the output, each finished chunk is written at its rows
through a memory map opened for that write only (so the resident memory stays flat in the
number of rows), and closing turns the columns into the output -- an ``.npz`` (one ``.npy``
member per column, copied in blocks) or a ``.parquet`` file (row groups of
:data:`ROW_GROUP` rows; array columns as fixed-size lists, their shapes in the schema
metadata) -- then removes the folder. Rows never written keep the status ``not_run`` and NaN
values, so an interrupted run still writes every finished chunk. :func:`read_output` reads
either format back into arrays.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ctrqp.batch.status import NOT_RUN
from ctrqp.errors import BatchError

__all__ = ["FORMATS", "ROW_GROUP", "FileSink", "MemorySink", "read_output"]

FORMATS = ("npz", "parquet")
"""Output formats, by suffix."""

ROW_GROUP = 65536
"""Rows per block when a file is assembled (and per parquet row group)."""

Columns = Mapping[str, tuple[tuple[int, ...], np.dtype]]


def _fill(dtype: np.dtype, name: str):
    if name == "status":
        return NOT_RUN
    return np.nan if dtype.kind == "f" else 0


class MemorySink:
    """Results as arrays in memory, every row preset to ``not_run``."""

    def __init__(self, columns: Columns, rows: int):
        self.arrays = {name: np.full((rows, *shape), _fill(dtype, name), dtype=dtype)
                       for name, (shape, dtype) in columns.items()}

    def write(self, index: np.ndarray, arrays: Mapping[str, np.ndarray]) -> None:
        """Put a chunk's rows at ``index``."""
        for name, out in self.arrays.items():
            out[index] = arrays[name]

    def close(self, complete: bool = True) -> dict[str, np.ndarray]:
        """The arrays."""
        return self.arrays


class FileSink:
    """Results streamed to ``path`` (``.npz`` or ``.parquet``); ``meta`` (JSON-able) is
    stored with them (npz member ``meta``, parquet schema metadata ``ctrqp``)."""

    def __init__(self, path: str | Path, columns: Columns, rows: int,
                 meta: Mapping[str, Any] | None = None):
        self.path = Path(path)
        self.format = self.path.suffix.lower().lstrip(".")
        if self.format not in FORMATS:
            raise BatchError(f"{path}: unknown output format (use .npz or .parquet)")
        self.columns = dict(columns)
        self.rows = rows
        self.meta = dict(meta or {})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.folder = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
        for name, (shape, dtype) in self.columns.items():
            self._preset(name, shape, dtype)

    def _file(self, name: str) -> Path:
        return self.folder / f"{name}.raw"

    def _preset(self, name: str, shape: tuple[int, ...], dtype: np.dtype) -> None:
        block = np.full((min(self.rows, ROW_GROUP), *shape), _fill(dtype, name), dtype=dtype)
        with open(self._file(name), "wb") as f:
            for a in range(0, self.rows, ROW_GROUP):
                f.write(block[:min(ROW_GROUP, self.rows - a)].tobytes())

    def _map(self, name: str, mode: Literal["r", "r+"]) -> np.memmap:
        shape, dtype = self.columns[name]
        return np.memmap(self._file(name), dtype=dtype, mode=mode, shape=(self.rows, *shape))

    def write(self, index: np.ndarray, arrays: Mapping[str, np.ndarray]) -> None:
        """Write a chunk's rows at ``index`` (a memory map per column, closed after)."""
        if self.rows == 0:
            return
        for name in self.columns:
            out = self._map(name, "r+")
            out[index] = arrays[name]
            out.flush()
            del out

    def _blocks(self, name: str) -> Iterable[np.ndarray]:
        if self.rows == 0:
            shape, dtype = self.columns[name]
            yield np.zeros((0, *shape), dtype=dtype)
            return
        for a in range(0, self.rows, ROW_GROUP):
            data = self._map(name, "r")
            block = np.array(data[a:a + ROW_GROUP])
            del data
            yield block

    def close(self, complete: bool = True) -> Path:
        """Assemble the output (``meta["complete"] = complete``), remove the temporary
        folder; returns the path."""
        meta = {**self.meta, "complete": bool(complete), "rows": self.rows,
                "shapes": {k: list(s) for k, (s, _) in self.columns.items()}}
        tmp = self.folder / f"out.{self.format}"
        try:
            (self._npz if self.format == "npz" else self._parquet)(tmp, meta)
            os.replace(tmp, self.path)
        finally:
            shutil.rmtree(self.folder, ignore_errors=True)
        return self.path

    def _npz(self, tmp: Path, meta: dict) -> None:
        fmt = np.lib.format
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
            for name, (shape, dtype) in self.columns.items():
                with zf.open(f"{name}.npy", "w", force_zip64=True) as fp:
                    fmt.write_array_header_2_0(fp, {"descr": fmt.dtype_to_descr(dtype),
                                                    "fortran_order": False,
                                                    "shape": (self.rows, *shape)})
                    for block in self._blocks(name):
                        fp.write(block.tobytes())
            with zf.open("meta.npy", "w") as fp:
                np.save(fp, np.array(json.dumps(meta)))

    def _parquet(self, tmp: Path, meta: dict) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        def arrow(name: str, block: np.ndarray):
            shape = self.columns[name][0]
            if not shape:
                return pa.array(block)
            return pa.FixedSizeListArray.from_arrays(pa.array(block.reshape(-1)),
                                                     int(np.prod(shape)))

        names = list(self.columns)
        streams = [self._blocks(name) for name in names]
        writer = None
        for blocks in zip(*streams, strict=True):
            table = pa.table({name: arrow(name, b) for name, b in zip(names, blocks,
                                                                       strict=True)})
            if writer is None:
                schema = table.schema.with_metadata({"ctrqp": json.dumps(meta)})
                writer = pq.ParquetWriter(tmp, schema)
            writer.write_table(table.cast(schema))
        if writer is not None:
            writer.close()


def read_output(path: str | Path, columns: Iterable[str] | None = None
                ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """``(arrays, meta)`` of an output written by :class:`FileSink` (``columns``: only
    these)."""
    path = Path(path)
    wanted = None if columns is None else list(columns)
    if path.suffix.lower() == ".npz":
        with np.load(path) as data:
            meta = json.loads(str(data["meta"]))
            names = [n for n in data.files if n != "meta"] if wanted is None else wanted
            return {n: data[n] for n in names}, meta
    import pyarrow.parquet as pq

    table = pq.read_table(path, columns=wanted)
    meta = json.loads(pq.read_schema(path).metadata[b"ctrqp"])
    out = {}
    for name in table.column_names:
        shape = tuple(meta["shapes"][name])
        col = table.column(name).combine_chunks()
        values = col.flatten().to_numpy() if shape else col.to_numpy(zero_copy_only=False)
        out[name] = np.asarray(values).reshape(-1, *shape)
    return out, meta
