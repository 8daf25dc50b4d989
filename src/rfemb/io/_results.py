"""Result files: a simulation's samples and metadata as CSV, NPZ or HDF5 (DESIGN §4).

:func:`save_result` writes, :func:`load_result` reads back a :class:`StoredResult`. Every
format holds the same content:

* arrays (N samples, n joints, k driven, F frames): ``t`` (N,) s; ``q``, ``qd``, ``qdd``
  (N, n) rad, rad/s, rad/s² (m, m/s, m/s² for prismatic joints); ``driving_torques``
  (N, k) N·m (N); ``frames`` (F, N, 3) m, the model's named frames;
* ``rfemb_result``: the layout (format version, joint names, 0-based driven joints, frame
  names, the tip frame, units of every array);
* ``metadata``: rfemb version, creation time, scenario, model source and SHA-256,
  parameters, solver settings, status and the caller's own entries (see :func:`save_result`).

CSV: ``# key: JSON`` lines (``rfemb_result`` first, then the metadata keys), one header
row, one row per sample written with ``%.17g`` (every float64 round-trips exactly). The
columns begin ``t, q1..qn, tip_x, tip_y, tip_z`` (DESIGN §4; the tip columns only when there
is a tip frame), then ``qd1..qdn, qdd1..qddn``, ``tau<j>`` for each driven joint number j,
and ``<frame>_x, _y, _z`` for the other frames. NPZ: the arrays plus the two JSON texts as
0-d string arrays. HDF5 (needs h5py, the ``hdf5`` extra): one dataset per array with a
``units`` attribute, the two JSON texts as attributes of the root group.

Every write is atomic (:func:`atomic_path`): a crash leaves either the previous file or
the complete new one under the final name.
"""

from __future__ import annotations

import datetime
import json
import zipfile
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rfemb._errors import ModelError
from rfemb.analysis import Scenario
from rfemb.integrate import SimulationResult
from rfemb.io._files import atomic_path

__all__ = ["FORMATS", "StoredResult", "load_result", "result_format", "save_result"]

FORMATS = {".csv": "csv", ".npz": "npz", ".h5": "hdf5", ".hdf5": "hdf5"}
"""Accepted file suffix -> format."""

FORMAT_VERSION = 1
"""Version of the file layout written by :func:`save_result`."""

LAYOUT_KEY = "rfemb_result"
ARRAYS = ("t", "q", "qd", "qdd", "driving_torques", "frames")
RESERVED = (
    "rfemb_version",
    "created",
    "scenario",
    "model_source",
    "model_sha256",
    "parameters",
    "solver",
    "status",
    LAYOUT_KEY,
)
"""Metadata keys written by :func:`save_result` (a caller's `metadata` may not use them)."""

LAYOUT_FIELDS = ("format_version", "joint_names", "driven", "frame_names", "tip_frame", "units")


@dataclass(frozen=True, eq=False)
class StoredResult:
    """The contents of a result file (:func:`load_result`).

    Attributes (N samples, n joints, k driven joints):
      t: (N,) s.  q, qd, qdd: (N, n) rad, rad/s, rad/s² (m, m/s, m/s² for prismatic joints).
      driving_torques: (N, k) N·m (N for prismatic) that realise the prescribed motion.
      driven: (k,) int, 0-based indices of the driven joints (paper numbering: index + 1).
      joint_names: (n,) names.  frames: frame name -> (N, 3) m positions in the base frame.
      tip_frame: name of the tip frame, or None.  units: array name -> unit, or one unit per
        column.  metadata: the JSON metadata written by :func:`save_result`.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    driving_torques: np.ndarray
    driven: np.ndarray
    joint_names: tuple[str, ...]
    frames: dict
    tip_frame: str | None
    units: dict
    metadata: dict

    def frame(self, name: str) -> np.ndarray:
        """(N, 3) m, positions of the frame `name`."""
        if name not in self.frames:
            raise ModelError(f"unknown frame {name!r}; stored frames: {sorted(self.frames)}")
        return self.frames[name]

    @property
    def tip(self) -> np.ndarray:
        """(N, 3) m, positions of the tip frame."""
        if self.tip_frame is None:
            raise ModelError(f"the result has no tip frame; stored frames: {sorted(self.frames)}")
        return self.frames[self.tip_frame]


def result_format(path) -> str:
    """ "csv", "npz" or "hdf5" from the suffix of `path`; for HDF5 also checks that h5py is installed."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ModelError(
            f"unsupported result file suffix {suffix or '(none)'!r} of {str(path)!r}; "
            f"expected one of {', '.join(FORMATS)}"
        )
    if FORMATS[suffix] == "hdf5":
        _h5py()
    return FORMATS[suffix]


def save_result(
    path, result: SimulationResult, scenario: Scenario | None = None, *, metadata: dict | None = None
) -> Path:
    """Write `result` to `path` atomically; the format follows the suffix (:data:`FORMATS`).

    Arguments:
      path: file name ending in .csv, .npz, .h5 or .hdf5.  result: the simulation.
      scenario: the scenario simulated, for the metadata and the tip frame (default: the
        frame named "tip" if there is one).
      metadata: extra JSON-compatible entries (string keys without ':' or line breaks, not
        one of :data:`RESERVED`); NumPy scalars and arrays are stored as numbers and lists.

    The stored metadata: ``rfemb_version``; ``created`` (ISO 8601, UTC); ``scenario`` (name);
    ``model_source`` and ``model_sha256`` (``Scenario.source`` / ``source_sha256``; None
    without a scenario); ``parameters`` (``Scenario.parameters`` plus braking_time, damping,
    t_brake, t_stop, t_end; empty without a scenario); ``solver`` (method, fallback, rtol,
    atol, max_step, sample_dt, n_steps, nfev); ``status``; then the caller's entries.
    Returns `path` as a Path.
    """
    path = Path(path)
    kind = result_format(path)
    if not isinstance(result, SimulationResult):
        raise ModelError(f"`result` must be a SimulationResult, got {type(result).__name__}")
    if scenario is not None and not isinstance(scenario, Scenario):
        raise ModelError(f"`scenario` must be a Scenario or None, got {type(scenario).__name__}")
    meta = _metadata(result, scenario, metadata)
    arrays, layout = _content(result, scenario)
    with atomic_path(path) as tmp:
        _WRITERS[kind](tmp, arrays, layout, meta)
    return path


def load_result(path) -> StoredResult:
    """Read a file written by :func:`save_result` (any of its formats).

    FileNotFoundError if `path` does not exist; ModelError if it is not such a file."""
    path = Path(path)
    kind = result_format(path)
    if not path.is_file():
        raise FileNotFoundError(2, "no such result file", str(path))
    arrays, layout, metadata = _READERS[kind](path)
    return _stored(path, arrays, layout, metadata)


# ---------------------------------------------------------------- content and metadata


def _content(result: SimulationResult, scenario: Scenario | None) -> tuple[dict, dict]:
    """The arrays and the layout of `result`."""
    model, driven, frames = result.model, [int(j) for j in result.driven], result.frames
    tip = scenario.tip_frame if scenario is not None else ("tip" if "tip" in frames else None)
    if tip is not None and tip not in frames:
        raise ModelError(f"the scenario's tip frame {tip!r} is not among the result's frames {sorted(frames)}")
    names = list(frames)
    stacked = np.stack([frames[f] for f in names]) if names else np.empty((0, result.t.size, 3))
    arrays = {
        "t": result.t,
        "q": result.q,
        "qd": result.qd,
        "qdd": result.qdd,
        "driving_torques": result.driving_torques,
        "frames": stacked,
    }
    layout = {
        "format_version": FORMAT_VERSION,
        "joint_names": list(model.names),
        "driven": driven,
        "frame_names": names,
        "tip_frame": tip,
        "units": _units(model.is_revolute, driven),
    }
    return {k: np.ascontiguousarray(v, dtype=float) for k, v in arrays.items()}, layout


def _units(revolute: np.ndarray, driven: list[int]) -> dict:
    """Array name -> unit (or one unit per column)."""
    coordinate = ["rad" if r else "m" for r in revolute]
    return {
        "t": "s",
        "q": coordinate,
        "qd": [u + "/s" for u in coordinate],
        "qdd": [u + "/s²" for u in coordinate],
        "driving_torques": ["N·m" if revolute[j] else "N" for j in driven],
        "frames": "m",
    }


def _metadata(result: SimulationResult, scenario: Scenario | None, extra: dict | None) -> dict:
    from rfemb._version import __version__

    extra = {} if extra is None else extra
    if not isinstance(extra, dict):
        raise ModelError(f"`metadata` must be a dict or None, got {type(extra).__name__}")
    for key in extra:
        _check_key(key)
    solver = {
        "method": result.method,
        "fallback": result.fallback,
        "rtol": result.rtol,
        "atol": result.atol,
        "max_step": result.max_step,
        "sample_dt": result.sample_dt,
        "n_steps": result.n_steps,
        "nfev": result.nfev,
    }
    meta = {
        "rfemb_version": __version__,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "scenario": None if scenario is None else scenario.name,
        "model_source": None if scenario is None else scenario.source,
        "model_sha256": None if scenario is None else scenario.source_sha256,
        "parameters": {} if scenario is None else _parameters(scenario),
        "solver": solver,
        "status": result.status.name.lower(),
        **extra,
    }
    _json(meta)  # fails here, before any file is opened, if an entry is not JSON-compatible
    return meta


def _parameters(scenario: Scenario) -> dict:
    return {
        **scenario.parameters,
        "braking_time": scenario.braking_time,
        "damping": scenario.damping,
        "t_brake": scenario.t_brake,
        "t_stop": scenario.t_stop,
        "t_end": scenario.t_end,
    }


def _check_key(key) -> None:
    if not isinstance(key, str) or not key or key != key.strip() or any(c in key for c in ":\r\n"):
        raise ModelError(
            f"metadata key {key!r} must be a non-empty string without ':', line breaks or surrounding spaces"
        )
    if key in RESERVED:
        raise ModelError(f"metadata key {key!r} is written by save_result itself; reserved keys: {', '.join(RESERVED)}")


def _plain(value):
    """JSON form of NumPy scalars and arrays (json.dumps `default`)."""
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON-compatible")


def _json(value) -> str:
    try:
        return json.dumps(value, ensure_ascii=False, default=_plain)
    except (TypeError, ValueError) as err:
        raise ModelError(f"result metadata must be JSON-compatible: {err}") from None


def _parse_json(path: Path, text, what: str):
    try:
        return json.loads(text)
    except (TypeError, ValueError, RecursionError) as err:  # RecursionError: nested too deeply to parse
        raise ModelError(f"{str(path)!r}: {what} is not valid JSON ({err})") from None


def _stored(path: Path, arrays: dict, layout, metadata) -> StoredResult:
    """StoredResult from what a reader found, after checking it is a complete, consistent result."""
    _check_layout(path, layout)
    if not isinstance(metadata, dict):
        raise ModelError(f"{str(path)!r}: metadata must be a JSON object, got {type(metadata).__name__}")
    missing = [name for name in ARRAYS if name not in arrays]
    if missing:
        raise ModelError(f"{str(path)!r}: missing arrays {', '.join(missing)}; an rfemb result has {', '.join(ARRAYS)}")
    arrays = {name: np.asarray(arrays[name]) for name in ARRAYS}
    N = arrays["t"].shape[0] if arrays["t"].ndim == 1 else -1  # -1: fails the check of t
    n = len(layout["joint_names"])
    expected = {
        "t": (N,),
        "q": (N, n),
        "qd": (N, n),
        "qdd": (N, n),
        "driving_torques": (N, len(layout["driven"])),
        "frames": (len(layout["frame_names"]), N, 3),
    }
    for name, shape in expected.items():
        if arrays[name].shape != shape or arrays[name].dtype != np.float64:
            raise ModelError(
                f"{str(path)!r}: array {name!r} is {arrays[name].dtype}{arrays[name].shape}; "
                f"expected float64{shape} (N samples, {n} joints)"
            )
    frames = dict(zip(layout["frame_names"], arrays.pop("frames")))
    return StoredResult(
        **arrays,
        driven=np.array(layout["driven"], dtype=int),
        joint_names=tuple(layout["joint_names"]),
        frames=frames,
        tip_frame=layout["tip_frame"],
        units=layout["units"],
        metadata=metadata,
    )


def _check_layout(path: Path, layout) -> None:
    if not isinstance(layout, dict) or set(layout) != set(LAYOUT_FIELDS):
        raise ModelError(f"{str(path)!r}: {LAYOUT_KEY} must be a JSON object with keys {', '.join(LAYOUT_FIELDS)}")
    if layout["format_version"] != FORMAT_VERSION:
        raise ModelError(
            f"{str(path)!r}: result format version {layout['format_version']!r}; "
            f"this rfemb reads version {FORMAT_VERSION}"
        )
    names, driven, frames = layout["joint_names"], layout["driven"], layout["frame_names"]
    well_formed = (
        all(isinstance(x, list) for x in (names, driven, frames))
        and all(isinstance(s, str) for s in names + frames)
        and len(set(frames)) == len(frames)
        and all(isinstance(j, int) and 0 <= j < len(names) for j in driven)
        and (layout["tip_frame"] is None or layout["tip_frame"] in frames)
        and isinstance(layout["units"], dict)
    )
    if not well_formed:
        raise ModelError(
            f"{str(path)!r}: inconsistent {LAYOUT_KEY} (joint names, driven joints within them, "
            "unique frame names, tip frame among them, units)"
        )


# ---------------------------------------------------------------- CSV


def _csv_blocks(layout: dict) -> list[tuple[str | int, list[str]]]:
    """The CSV's column blocks in order: (array name, or frame index, column names)."""
    n, frames, tip = len(layout["joint_names"]), layout["frame_names"], layout["tip_frame"]

    def numbered(prefix, indices):
        return [f"{prefix}{i + 1}" for i in indices]

    def xyz(label):
        return [f"{label}_{c}" for c in "xyz"]

    blocks = [("t", ["t"]), ("q", numbered("q", range(n)))]
    blocks += [(frames.index(tip), xyz("tip"))] if tip is not None else []
    blocks += [
        ("qd", numbered("qd", range(n))),
        ("qdd", numbered("qdd", range(n))),
        ("driving_torques", numbered("tau", layout["driven"])),
    ]
    return blocks + [(i, xyz(name)) for i, name in enumerate(frames) if name != tip]


def _write_csv(tmp: Path, arrays: dict, layout: dict, metadata: dict) -> None:
    blocks = _csv_blocks(layout)
    columns = [c for _, names in blocks for c in names]
    bad = sorted({c for c in columns if columns.count(c) > 1 or any(ch in c for ch in ",\r\n")})
    if bad:
        raise ModelError(
            f"frame names give duplicate CSV columns or columns with ',' or line breaks: {bad}; "
            "rename the frames or write .npz/.h5"
        )
    table = np.column_stack([arrays["frames"][src] if isinstance(src, int) else arrays[src] for src, _ in blocks])
    with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
        fh.writelines(f"# {key}: {_json(value)}\n" for key, value in {LAYOUT_KEY: layout, **metadata}.items())
        np.savetxt(fh, table, delimiter=",", header=",".join(columns), comments="", fmt="%.17g")


def _read_csv(path: Path) -> tuple[dict, dict, dict]:
    with open(path, encoding="utf-8") as fh:
        entries, header = _csv_comments(path, fh)
        if LAYOUT_KEY not in entries:
            raise ModelError(f"{str(path)!r}: no '# {LAYOUT_KEY}: {{...}}' line; expected a CSV written by save_result")
        layout = entries.pop(LAYOUT_KEY)
        _check_layout(path, layout)
        blocks = _csv_blocks(layout)
        columns = [c for _, names in blocks for c in names]
        if header != columns:
            raise ModelError(
                f"{str(path)!r}: header {','.join(header)!r} does not match its layout; expected {','.join(columns)!r}"
            )
        try:
            table = np.loadtxt(fh, delimiter=",", ndmin=2).reshape(-1, len(columns))
        except (UnicodeDecodeError, ValueError) as err:
            raise ModelError(f"{str(path)!r}: rows must hold {len(columns)} numbers each ({err})") from None
    return _csv_arrays(table, blocks), layout, entries


def _csv_comments(path: Path, fh) -> tuple[dict, list[str]]:
    """The `# key: JSON` entries and the header's column names (reads up to the header)."""
    entries = {}
    for number, line in enumerate(_text_lines(path, fh), 1):
        if not line.startswith("#"):
            return entries, line.rstrip("\r\n").split(",")
        key, sep, value = line[1:].strip().partition(": ")
        if not sep:
            raise ModelError(f"{str(path)!r} line {number}: expected '# key: JSON value', got {line.strip()!r}")
        entries[key] = _parse_json(path, value, f"line {number} ({key})")
    raise ModelError(f"{str(path)!r}: no header row after the '#' lines")


def _text_lines(path: Path, fh) -> Iterator[str]:
    try:
        for line in fh:  # noqa: UP028 (`yield from` would close `fh` when this generator is closed)
            yield line
    except UnicodeDecodeError:
        raise ModelError(f"{str(path)!r}: not a UTF-8 text file; expected a CSV written by save_result") from None


def _csv_arrays(table: np.ndarray, blocks) -> dict:
    arrays, frames, start = {}, {}, 0
    for src, names in blocks:
        part, start = table[:, start : start + len(names)], start + len(names)
        if isinstance(src, int):
            frames[src] = part
        else:
            arrays[src] = part[:, 0] if src == "t" else part
    arrays["frames"] = np.array([frames[i] for i in sorted(frames)]).reshape(len(frames), table.shape[0], 3)
    return {k: np.ascontiguousarray(v) for k, v in arrays.items()}


# ---------------------------------------------------------------- NPZ


def _write_npz(tmp: Path, arrays: dict, layout: dict, metadata: dict) -> None:
    np.savez(tmp, **arrays, metadata=np.array(_json(metadata)), **{LAYOUT_KEY: np.array(_json(layout))})


def _read_npz(path: Path) -> tuple[dict, dict, dict]:
    failure = f"{str(path)!r}: not an NPZ archive written by save_result"
    damaged = (OSError, EOFError, ValueError, zipfile.BadZipFile, zlib.error)
    try:
        data = np.load(path, allow_pickle=False)
    except damaged as err:
        raise ModelError(f"{failure} ({err})") from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ModelError(f"{failure} (it holds a single .npy array)")
    try:
        with data:
            entries = {key: data[key] for key in data.files}  # a damaged entry fails here
    except damaged as err:
        raise ModelError(f"{failure} ({err})") from None
    texts = [entries.pop(key, None) for key in (LAYOUT_KEY, "metadata")]
    if any(text is None or text.shape != () or text.dtype.kind != "U" for text in texts):
        raise ModelError(f"{str(path)!r}: expected text entries {LAYOUT_KEY!r} and 'metadata' of an rfemb result")
    layout, metadata = (_parse_json(path, str(text), key) for text, key in zip(texts, (LAYOUT_KEY, "metadata")))
    return entries, layout, metadata


# ---------------------------------------------------------------- HDF5


def _h5py():
    try:
        import h5py
    except ImportError:
        raise ModelError(
            "HDF5 result files need h5py: install the `hdf5` extra (pip install 'rfemb[hdf5]') or write .csv/.npz"
        ) from None
    return h5py


def _write_hdf5(tmp: Path, arrays: dict, layout: dict, metadata: dict) -> None:
    h5py = _h5py()
    with h5py.File(tmp, "w") as f:
        f.attrs[LAYOUT_KEY], f.attrs["metadata"] = _json(layout), _json(metadata)
        for name, values in arrays.items():
            dataset = f.create_dataset(name, data=values)
            dataset.attrs.create("units", layout["units"][name], dtype=h5py.string_dtype())


def _read_hdf5(path: Path) -> tuple[dict, dict, dict]:
    h5py = _h5py()
    try:
        with h5py.File(path, "r") as f:
            texts = [f.attrs.get(key) for key in (LAYOUT_KEY, "metadata")]
            arrays = {name: f[name][()] for name in ARRAYS if isinstance(f.get(name), h5py.Dataset)}
    except OSError as err:
        raise ModelError(f"{str(path)!r}: not an HDF5 file ({err})") from None
    if not all(isinstance(text, str) for text in texts):
        raise ModelError(f"{str(path)!r}: expected text attributes {LAYOUT_KEY!r} and 'metadata' of an rfemb result")
    layout, metadata = (_parse_json(path, text, key) for text, key in zip(texts, (LAYOUT_KEY, "metadata")))
    return arrays, layout, metadata


_WRITERS = {"csv": _write_csv, "npz": _write_npz, "hdf5": _write_hdf5}
_READERS = {"csv": _read_csv, "npz": _read_npz, "hdf5": _read_hdf5}
