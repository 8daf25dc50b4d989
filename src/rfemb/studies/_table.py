"""The study table: a CSV file, `#` metadata lines, a header and one row per case.

While a study runs, rows are appended as chunks finish (:func:`appending`: flushed and
fsynced); before and after, the whole table is written atomically (:func:`write_table`,
through :func:`rfemb.io.atomic_path`: fsynced, permissions from the umask), at the end
sorted by case id. Reading it back (:func:`read_table`) leaves out an incomplete last line,
so a killed run's table resumes (:func:`resumable_rows`).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rfemb._errors import ModelError
from rfemb.io import atomic_path
from rfemb.studies._evaluate import STATUS_ERROR
from rfemb.studies._study import Study

__all__ = ["StudyTable", "read_table", "check_table_path", "resumable_rows", "write_table", "appending"]


@dataclass(frozen=True)
class StudyTable:
    """A study table read back.

    Attributes:
      metadata: the `#` lines, {key: JSON value}.
      columns: the header, [str].
      rows: the complete rows, [[str, ...]], each as long as the header.
    """

    metadata: dict
    columns: list
    rows: list

    def column(self, name: str) -> list[str]:
        """Every row's cell in one column.

        Args:
          name: the column's header.
        """
        at = self.columns.index(name)
        return [row[at] for row in self.rows]


def read_table(path: Path) -> StudyTable:
    """The study table in a file; an incomplete last line (a killed run's) is left out.

    Args:
      path: the CSV file.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ModelError(f"{path}: not a study table (not UTF-8 text)") from None
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    lines = text.splitlines(keepends=True)
    metadata = {}
    while lines and lines[0].startswith("#"):
        key, _, value = lines.pop(0)[1:].partition(":")
        with contextlib.suppress(json.JSONDecodeError):
            metadata[key.strip()] = json.loads(value)
    records = list(csv.reader(lines))
    if not records:
        raise ModelError(f"{path}: not a study table (no header)")
    return StudyTable(metadata, records[0], [r for r in records[1:] if len(r) == len(records[0])])


def check_table_path(path) -> Path:
    """The path as a Path if it names a CSV file (suffix .csv, any case); ModelError otherwise.

    Args:
      path: the table's path (str or Path).
    """
    path = Path(path)
    if path.suffix.lower() != ".csv":
        raise ModelError(f"{str(path)!r}: a study table is CSV; expected a file name ending in .csv")
    return path


def resumable_rows(study: Study, path: Path, *, retry_errors: bool = False) -> dict[int, list[str]]:
    """index -> row of an existing table to keep when resuming it, once checked that the
    study made it (ModelError otherwise).

    Args:
      study: the study resuming the table.
      path: the table.
      retry_errors: leave out the error rows, so that their cases are computed again.
    """
    table = read_table(path)
    if table.metadata.get("spec_sha256") != study.digest:
        raise ModelError(
            f"{path} was made by another study ({_difference(table.metadata, study.metadata())}); "
            "refusing to resume it: use another --out, or --overwrite to start again"
        )
    if table.columns != study.columns():
        raise ModelError(
            f"{path}: columns {table.columns} differ from this study's {study.columns()}; refusing to resume it"
        )
    position = {case_id: index for index, case_id in enumerate(study.case_ids)}
    rows, status = {}, table.columns.index("status")
    for row in table.rows:
        if row[0] not in position:
            raise ModelError(f"{path}: case {row[0]!r} is not a case of this study; refusing to resume it")
        if not (retry_errors and row[status] == STATUS_ERROR):
            rows.setdefault(position[row[0]], row)
    return rows


def _difference(found: dict, wanted: dict) -> str:
    """What differs between a table's metadata and the study's, for the refusal message."""
    if "spec_sha256" not in found:
        return "no study metadata"
    differ = [key for key in ("model_id", "parameters", "metrics", "chunk") if found.get(key) != wanted[key]]
    return f"{', '.join(differ) or 'spec'} differ"


def write_table(path: Path, study: Study, rows: Iterable[list[str]]) -> None:
    """The whole table written over `path`, atomically.

    Args:
      path: the CSV file.
      study: the study (metadata lines and header).
      rows: the rows, in the order they are written.
    """
    head = "".join(f"# {key}: {json.dumps(value, ensure_ascii=False)}\n" for key, value in study.metadata().items())
    with atomic_path(path) as tmp:
        tmp.write_text(head + _csv_text([study.columns(), *rows]), encoding="utf-8", newline="")


@contextlib.contextmanager
def appending(path: Path) -> Iterator[Callable[[Iterable[list[str]]], None]]:
    """A function that appends rows to the table at `path`, each call flushed and fsynced.

    Args:
      path: an existing table (see :func:`write_table`).
    """
    with open(path, "a", encoding="utf-8", newline="") as fh:

        def append(rows: Iterable[list[str]]) -> None:
            """Append `rows` (each a list of cells), flushed and fsynced."""
            fh.write(_csv_text(rows))
            fh.flush()
            os.fsync(fh.fileno())

        yield append


def _csv_text(rows: Iterable[list[str]]) -> str:
    """The rows as CSV lines ("\\n" line ends)."""
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    return buffer.getvalue()
