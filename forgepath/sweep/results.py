"""The sweep folder: a manifest, a journal of rows written as they arrive, and the final table.

    out/deburr_robustness/
      manifest.json     the sweep (its key, its dimensions, the scenario document); written first
      rows.jsonl        one JSON line per finished run, appended and flushed as each arrives
      results.parquet   the table, one row per run sorted by run id (written at the end)
      results.csv       the same table as CSV
      summary.json      pass rates and metric percentiles (forgepath.sweep.summary)
      plots/*.png       metrics against dimensions, pass/fail maps (forgepath.sweep.plots)

**Surviving a kill.** The journal is the only state: a line is written whole with one
``write`` and flushed, so a killed sweep loses at most the line being written, which is cut
off on the next open (and its run done again). Rerunning the same command finds the
manifest, checks that it is the same sweep (:meth:`forgepath.sweep.spec.Sweep.key`), skips
the run ids in the journal and appends the rest. The table is rebuilt from the journal, so it
is the same however often the sweep was interrupted and in whatever order the workers finished.

**The folder rule.** ``-o FOLDER`` must be new or empty, or hold a manifest of the *same*
sweep (then the sweep resumes, no ``--force`` needed); anything else is refused unless
``--force``, which deletes the folder and starts over.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import uuid
from pathlib import Path
from typing import Any, Iterable

from forgepath.output_folder import OutputExistsError

MANIFEST = "manifest.json"
JOURNAL = "rows.jsonl"
TABLE = "results.parquet"
CSV = "results.csv"
SUMMARY = "summary.json"
PLOTS = "plots"
FORMAT = "forgepath-sweep/1"

# Columns that depend on the machine and its load, not on the sweep: the same sweep gives the
# same table apart from these (and the metrics measuring wall-clock time).
TIMING_COLUMNS = ("plan_s", "sim_s", "wall_s", "cpu_s", "worker")
TIMING_METRICS = ("qp_solve_us_p50", "qp_solve_us_p99", "step_us_p50", "step_us_p99", "realtime_factor")


def _temporary(path: Path) -> Path:
    """A new hidden name next to `path` to write it under. The writer creates the file, with
    the usual permissions (umask): mkstemp's would be 0600, which a web server serving a report
    folder with its robustness sweep could not read."""
    return path.parent / f".{path.name}.{uuid.uuid4().hex[:12]}.partial"


def write_atomically(path: Path, data: bytes | str) -> None:
    """Write `path` whole or not at all (a temporary file next to it, then a rename)."""
    path = Path(path)
    tmp = _temporary(path)
    try:
        with open(tmp, "xb") as f:
            f.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _json_default(value: Any) -> Any:
    if isinstance(value, (set, tuple)):
        return list(value)
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "item"):  # numpy scalars
        return value.item()
    raise TypeError(f"cannot write {type(value).__name__} as JSON")


def dumps(data: Any, indent: int | None = None) -> str:
    """JSON with NaN and infinities as null (strict JSON, which other tools read)."""
    return json.dumps(_finite(data), indent=indent, default=_json_default, allow_nan=False)


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


class ResultStore:
    """The sweep folder of one sweep (see the module docstring); open it with :func:`open_store`."""

    def __init__(self, folder: Path, manifest: dict):
        self.folder = Path(folder)
        self.manifest = manifest
        self._journal = self.folder / JOURNAL
        self._repair()
        self._file = open(self._journal, "a", encoding="utf-8")

    def _repair(self) -> None:
        """Cut a line left unfinished by a kill (the journal then ends in a whole line)."""
        if not self._journal.exists():
            return
        with open(self._journal, "rb+") as f:
            data = f.read()
            if data and not data.endswith(b"\n"):
                f.truncate(data.rfind(b"\n") + 1)

    def records(self) -> list[dict]:
        """Every finished run's record, one per run id (the last written wins)."""
        by_id: dict[str, dict] = {}
        if self._journal.exists():
            with open(self._journal, encoding="utf-8") as f:
                for line in f:
                    if not line.strip():
                        continue
                    try:
                        record = json.loads(line)
                    except json.JSONDecodeError:
                        continue  # a line cut by a kill mid-write
                    by_id[record["run_id"]] = record
        return list(by_id.values())

    def done_ids(self) -> set[str]:
        return {r["run_id"] for r in self.records()}

    def append(self, record: dict) -> None:
        """Add one run's record: one whole line, flushed to the operating system at once."""
        self._file.write(dumps(record) + "\n")
        self._file.flush()

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "ResultStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_manifest(folder: Path) -> dict | None:
    path = Path(folder) / MANIFEST
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("format") == FORMAT else None


def open_store(folder: str | Path, manifest: dict, force: bool = False) -> tuple[ResultStore, bool]:
    """The store of the sweep described by `manifest` (which has its ``sweep_key``) in `folder`.

    Returns:
        (store, resumed): resumed is True when `folder` already held this sweep.

    Raises:
        OutputExistsError: `folder` is not empty and holds something else than this sweep,
            and `force` is False.
    """
    folder = Path(folder)
    resumed = False
    if folder.exists() and not folder.is_dir():
        if not force:
            raise OutputExistsError(f"{folder} exists and is not a folder: choose another output folder")
        folder.unlink()
    if folder.is_dir() and any(folder.iterdir()):
        existing = read_manifest(folder)
        if force:
            shutil.rmtree(folder)
        elif existing is None:
            raise OutputExistsError(
                f"{folder} exists, is not empty and holds no sweep: choose a new folder, or pass --force to replace it"
            )
        elif existing.get("sweep_key") != manifest["sweep_key"]:
            raise OutputExistsError(
                f"{folder} holds another sweep ('{existing.get('name')}', key {existing.get('sweep_key')}; this one is "
                f"{manifest['sweep_key']}): choose a new folder, or pass --force to replace it"
            )
        else:
            resumed = True
    folder.mkdir(parents=True, exist_ok=True)
    if not resumed:
        write_atomically(folder / MANIFEST, dumps(manifest, indent=2) + "\n")
    return ResultStore(folder, manifest), resumed


# -- the table -------------------------------------------------------------------------------------


def _column_values(values: list) -> tuple[str, list]:
    """(arrow type name, values) for one column: numbers, booleans, or text (lists as JSON)."""
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return "bool", values
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return "int64", values
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return "float64", [None if v is None else float(v) for v in values]
    if not present:
        return "float64", values
    return "string", [None if v is None else (v if isinstance(v, str) else json.dumps(v)) for v in values]


def table_columns(records: Iterable[dict], dimension_keys: list[str]) -> dict[str, list]:
    """The table's columns (name -> values), one row per record, sorted by run id.

    Columns: run_id, point, controller, seed, noise_seed, plan_key, the dimensions (by key
    path, SI), status, reason (the failed criteria and safety events), error, every metric,
    then the timing columns (plan_s, sim_s, wall_s, cpu_s: the worker process's CPU time,
    worker).
    """
    rows = sorted(records, key=lambda r: r["run_id"])
    metrics: list[str] = []
    for r in rows:
        for name in r.get("metrics") or {}:
            if name not in metrics:
                metrics.append(name)
    columns: dict[str, list] = {}
    for name in ("run_id", "point", "controller", "seed", "noise_seed", "plan_key"):
        columns[name] = [r.get(name) for r in rows]
    for key in dimension_keys:
        columns[key] = [(r.get("params") or {}).get(key) for r in rows]
    for name in ("status", "reason", "error"):
        columns[name] = [r.get(name) for r in rows]
    for name in metrics:
        columns[name] = [(r.get("metrics") or {}).get(name) for r in rows]
    for name in TIMING_COLUMNS:
        columns[name] = [r.get(name) for r in rows]
    return columns


def write_table(folder: Path, records: list[dict], dimension_keys: list[str], metadata: dict | None = None) -> Path:
    """results.parquet and results.csv from `records` (each written whole, then renamed)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    columns = table_columns(records, dimension_keys)
    arrays, names = [], []
    for name, values in columns.items():
        kind, values = _column_values(values)
        arrays.append(pa.array(values, type=getattr(pa, kind)()))
        names.append(name)
    table = pa.Table.from_arrays(arrays, names=names)
    if metadata:
        table = table.replace_schema_metadata({"forgepath_sweep": dumps(metadata)})
    folder = Path(folder)
    for name, write in ((TABLE, lambda t, p: pq.write_table(t, p)), (CSV, lambda t, p: pacsv.write_csv(t, p))):
        tmp = _temporary(folder / name)
        try:
            write(table, str(tmp))
            os.replace(tmp, folder / name)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    return folder / TABLE


def read_table(folder: str | Path) -> dict[str, list]:
    """results.parquet as columns (name -> Python values)."""
    import pyarrow.parquet as pq

    return pq.read_table(Path(folder) / TABLE).to_pydict()


__all__ = ["CSV", "JOURNAL", "MANIFEST", "SUMMARY", "TABLE", "TIMING_COLUMNS", "TIMING_METRICS", "ResultStore",
           "open_store", "read_manifest", "read_table", "table_columns", "write_atomically", "write_table"]  # fmt: skip
