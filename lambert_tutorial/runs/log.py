"""log.csv: the append-only training log, one row per update, that survives kills and resumes."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Mapping, Sequence

from lambert_tutorial.runs.files import atomic_write


def complete_rows(path: Path) -> list[dict[str, str]]:
    """The complete rows of a log.csv as dicts of strings: a torn last line (a row a live run is still writing,
    or one a kill cut short: no trailing newline yet) is left out."""
    text = Path(path).read_text(encoding="utf-8") if Path(path).exists() else ""
    text = text if text.endswith("\n") else text[: text.rfind("\n") + 1]
    return list(csv.DictReader(io.StringIO(text, newline="")))


class RunLog:
    """Append-only CSV log of training updates that survives kills and resumes."""

    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        """Open (or create) the log at `path`. An existing file must have `columns` or fewer: a log written before
        a column was added gains it (empty in the old rows); one with a column this run does not log is refused."""
        self.path = Path(path)
        self.columns = list(columns)
        if "update" not in self.columns:
            raise ValueError(f"RunLog columns must include 'update'; got {self.columns}")
        if len(set(self.columns)) != len(self.columns):
            raise ValueError(f"RunLog columns contain duplicates: {self.columns}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        header = self._read_header()
        if header is None:
            self._write_rows([])
        elif not set(header) <= set(self.columns):
            raise ValueError(
                f"{self.path} has header {header} but this run logs {self.columns}; "
                "use a new run directory or the matching columns"
            )
        elif header != self.columns:  # an older log: rewrite it with the new columns, old rows kept
            self._write_rows(self.rows())

    def _read_header(self) -> list[str] | None:
        """Header of the existing file, or None when the file is missing or empty."""
        if not self.path.exists() or self.path.stat().st_size == 0:
            return None
        with open(self.path, newline="", encoding="utf-8") as f:
            return next(csv.reader(f), None)

    def append(self, row: Mapping[str, float | int | str]) -> None:
        """Write one row (missing columns empty) and flush it to the OS."""
        unknown = [k for k in row if k not in self.columns]
        if unknown:
            raise ValueError(f"unknown RunLog columns {unknown}; known columns are {self.columns}")
        if "update" not in row:
            raise ValueError("RunLog row needs an 'update' value (truncate() relies on it)")
        # Reopen per row: closing flushes, so a kill loses at most the row being written.
        with open(self.path, "a", newline="", encoding="utf-8") as f:
            csv.DictWriter(f, self.columns, restval="").writerow(row)

    def write(self, row: Mapping[str, float | int | str]) -> None:
        """append, as one of training's sinks."""
        self.append(row)

    def rows(self) -> list[dict[str, str]]:
        """All complete rows as dicts of strings (a torn last line is ignored)."""
        return complete_rows(self.path)

    def truncate(self, after_update: int) -> None:
        """Atomically keep only rows with update <= after_update (and drop a torn last line)."""
        kept = []
        for i, row in enumerate(self.rows(), start=2):
            try:
                update = float(row["update"])
            except (TypeError, ValueError):
                raise ValueError(
                    f"{self.path} line {i}: 'update' is {row['update']!r}, not a number; "
                    "fix or remove that line"
                ) from None
            if update <= after_update:
                kept.append(row)
        self._write_rows(kept)

    def _write_rows(self, rows: list[dict[str, str]]) -> None:
        """Atomically replace the file with the header plus `rows`."""
        buf = io.StringIO(newline="")
        writer = csv.DictWriter(buf, self.columns, restval="", extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write(self.path, lambda f: f.write(buf.getvalue().encode("utf-8")))
