"""tcs from Python: the tether-tugging risk engine's runs as dicts and pandas
tables.

    import tcs
    metrics, ts = tcs.simulate({"thrust_n": 2, "duration_s": 1000})
    run = tcs.run_campaign("campaigns/quick.json", out="reports/quick", threads=2)
    runs = tcs.load_campaign("reports/quick")          # one row per run, as runs.csv

The runs are the engine's own (the same code as the `tcs` command line):
``simulate`` gives what ``tcs simulate --out`` writes (metrics.json as a
dict, timeseries.csv as a DataFrame), ``run_campaign`` writes the folder
``tcs campaign run`` writes, byte for byte. The GIL is released while runs
execute, so other Python threads keep running.

Errors are exceptions with the message ``tcs`` prints (file, line, field):
``InputError`` (a ValueError; the CLI's exit 2), ``NumericalError`` (an
ArithmeticError; exit 3), ``FileError`` (an OSError; exit 4),
``RunsFailedError`` (exit 5: a campaign finished with failed runs), all
subclasses of ``TcsError``.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import pathlib
from typing import Any, Mapping, Optional, Tuple, Union

import numpy as np
import pandas as pd

__all__ = [
    "simulate",
    "run_campaign",
    "load_campaign",
    "report",
    "CampaignRun",
    "TcsError",
    "InputError",
    "NumericalError",
    "FileError",
    "RunsFailedError",
    "InternalError",
    "TIMESERIES_COLUMNS",
    "MAX_SERIES_SAMPLES",
]


class TcsError(Exception):
    """Any failure reported by tcs."""


class InputError(TcsError, ValueError):
    """Bad input: a malformed scenario or campaign (the message names the
    field, and the file and line), a non-physical value, a limit exceeded,
    an output folder that belongs to another campaign (the CLI's exit 2)."""


class NumericalError(TcsError, ArithmeticError):
    """The run failed numerically; the message gives the time and the state
    (the CLI's exit 3)."""


class FileError(TcsError, OSError):
    """A file could not be read or written, or the output folder is locked
    by another tcs process (the CLI's exit 4)."""


class InternalError(TcsError, RuntimeError):
    """A bug in tcs (a caught panic); please report it."""


class RunsFailedError(TcsError, RuntimeError):
    """A campaign finished, but some runs failed (numerical failure, invalid
    sample); their records carry the message (the CLI's exit 5). The folder
    is complete; ``.result`` is the :class:`CampaignRun`."""

    def __init__(self, message: str, result: "CampaignRun"):
        super().__init__(message)
        self.result = result


# After the exception classes: the native module raises them by name.
from . import _native  # noqa: E402

__version__ = _native.VERSION

#: Columns of the time series (units in the names), as in timeseries.csv.
TIMESERIES_COLUMNS: Tuple[str, ...] = tuple(_native.TIMESERIES_COLUMNS)

#: The most rows a time series may have (duration / sample_every), as the
#: CLI's ``--sample-every`` bound.
MAX_SERIES_SAMPLES: int = int(_native.MAX_SERIES_SAMPLES)

PathLike = Union[str, "os.PathLike[str]"]


def _plain(x: Any) -> Any:
    """numpy scalars and arrays in a dict, as JSON numbers and lists."""
    if isinstance(x, (np.generic, np.ndarray)):
        return x.tolist()
    raise TypeError(f"Object of type {type(x).__name__} is not JSON serializable")


def _source(doc: Union[PathLike, Mapping[str, Any]], what: str) -> dict:
    """The native functions' input: a file path (read as the CLI reads it,
    messages name the file) or a dict (sent as JSON, messages name
    ``<what dict>`` and the field)."""
    if isinstance(doc, Mapping):
        try:
            # One key per line, so that a message's line points at the key;
            # NaN and infinities are not JSON.
            text = json.dumps(doc, indent=2, allow_nan=False, default=_plain)
        except (TypeError, ValueError) as e:
            raise InputError(f"<{what} dict>: not representable as JSON: {e}") from None
        return {"text": text, "origin": f"<{what} dict>"}
    if isinstance(doc, (str, os.PathLike)):
        return {"path": os.fspath(doc)}
    raise InputError(f"{what}: expected a dict or a path to a JSON file, got {type(doc).__name__}")


def simulate(
    scenario: Union[Mapping[str, Any], PathLike], *, sample_every: float = 1.0
) -> Tuple[dict, pd.DataFrame]:
    """Runs one scenario, as ``tcs simulate FILE --out DIR --sample-every S``.

    ``scenario`` is the content of a scenario file as a dict (every field
    optional; defaults are the paper's reference state) or the path of one.
    Returns ``(metrics, timeseries)``: ``metrics`` is the content of
    ``metrics.json`` (a dict), ``timeseries`` the rows of ``timeseries.csv``
    (one every ``sample_every`` seconds, and at the start and end; units in
    the column names). ``sample_every`` must be positive and give at most
    ``MAX_SERIES_SAMPLES`` rows, as the CLI's ``--sample-every``.
    """
    # A number, not a string that reads as one (the CLI's flag is a number
    # too, and float("1") would hide a mistyped notebook cell).
    if isinstance(sample_every, bool) or not isinstance(sample_every, (int, float, np.integer, np.floating)):
        raise InputError(f"sample_every: expected a number of seconds, got {sample_every!r}")
    sample_every_s = float(sample_every)
    metrics, columns, data = _native.simulate(**_source(scenario, "scenario"), sample_every_s=sample_every_s)
    rows = np.frombuffer(data, dtype=np.float64).reshape(-1, len(columns))
    return json.loads(metrics), pd.DataFrame(rows.copy(), columns=list(columns))


@dataclasses.dataclass(frozen=True)
class CampaignRun:
    """What :func:`run_campaign` did, and the folder it wrote."""

    #: The output folder (campaign.json, manifest.json, runs.jsonl, runs.csv,
    #: risk_map.json, summary.json).
    out: pathlib.Path
    #: Runs of the campaign.
    in_scope: int
    #: Runs already in the journal (``resume=True``).
    already_done: int
    #: Runs made by this call.
    ran: int
    wall_s: float
    threads: int
    #: Runs of the journal that failed, and the first of their indices.
    failed: int
    first_failed: Tuple[int, ...]

    @property
    def summary(self) -> dict:
        """``summary.json``: margin statistics per thrust level."""
        return json.loads((self.out / "summary.json").read_text())

    @property
    def risk_map(self) -> dict:
        """``risk_map.json``: risk probabilities (Wilson intervals) per thrust level and cell."""
        return json.loads((self.out / "risk_map.json").read_text())

    def runs(self) -> pd.DataFrame:
        """One row per run, as ``runs.csv`` (:func:`load_campaign`)."""
        return load_campaign(self.out)


def run_campaign(
    campaign: Union[Mapping[str, Any], PathLike],
    out: Optional[PathLike] = None,
    threads: Optional[int] = None,
    resume: bool = False,
    allow_failures: bool = False,
) -> CampaignRun:
    """Runs a campaign, as ``tcs campaign run FILE --out OUT --threads N [--resume]``.

    ``campaign`` is a campaign file's content (dict) or its path. The folder
    ``out`` (default ``reports/<name>``, as the CLI) gets the same files as
    the CLI writes; ``runs.jsonl`` is byte-identical to the CLI's for the same
    campaign, whatever ``threads``. ``resume=True`` finishes an interrupted
    folder. When some runs failed, raises :class:`RunsFailedError` (whose
    ``.result`` is the returned value) unless ``allow_failures``.

    Ctrl-C (a KeyboardInterrupt, a Jupyter kernel interrupt) stops the
    campaign as SIGINT stops the CLI: the runs in flight finish and stay in
    the journal, the manifest counts them, KeyboardInterrupt is raised, and
    ``resume=True`` finishes the folder.
    """
    for name, flag in (("resume", resume), ("allow_failures", allow_failures)):
        if not isinstance(flag, (bool, np.bool_)):
            raise InputError(f"{name}: expected True or False, got {flag!r}")
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
            raise InputError(f"threads: expected a whole number, got {threads!r}")
        threads = int(threads)
        # The native side checks the bound; it receives 64-bit numbers.
        if not -(2**63) <= threads < 2**63:
            raise InputError(f"threads: must be in 1..={_native.MAX_THREADS}, got {threads}")
    d = _native.run_campaign(
        **_source(campaign, "campaign"),
        out=None if out is None else os.fspath(out),
        threads=threads,
        resume=bool(resume),
    )
    result = CampaignRun(
        out=pathlib.Path(d["out"]),
        in_scope=d["in_scope"],
        already_done=d["already_done"],
        ran=d["ran"],
        wall_s=d["wall_s"],
        threads=d["threads"],
        failed=d["failed"],
        first_failed=tuple(d["first_failed"]),
    )
    if result.failed and not allow_failures:
        first = ", ".join(map(str, result.first_failed))
        more = ", ..." if result.failed > len(result.first_failed) else ""
        raise RunsFailedError(
            f"{result.failed} of {result.in_scope} runs failed (first indices: {first}{more}); "
            "their records carry the message (pass allow_failures=True to accept)",
            result,
        )
    return result


def load_campaign(dir: PathLike) -> pd.DataFrame:
    """The runs of a campaign folder, one row per run: the table of
    ``runs.csv`` (same columns, units in the names, same numbers as
    ``runs.jsonl``), made from the folder's journal, so it works on a folder
    still being written too (its finished runs)."""
    data = _native.runs_csv(os.fspath(dir))
    return pd.read_csv(io.BytesIO(data), **_EXACT_FLOATS)


def report(dir: PathLike) -> pathlib.Path:
    """Draws the report of an output folder of any kind (``simulate``,
    campaign, envelope, rare, sensitivity), as ``tcs report DIR`` does:
    figures (SVG, PNG and their data as JSON) in ``DIR/figures/`` and a
    self-contained ``DIR/report.html``, which it returns. A missing or
    damaged file of the folder raises :class:`InputError` naming it."""
    d = _native.report(os.fspath(dir))
    return pathlib.Path(d["html"])


# Each number of a CSV parses to the bits of the value written (the shortest
# round-trip text): pandas 3's default parser does; pandas 2 needs
# float_precision="round_trip" (deprecated in 3).
_EXACT_FLOATS = {"float_precision": "round_trip"} if int(pd.__version__.split(".")[0]) < 3 else {}
