"""Recorded ball flights: motion-capture exports, free-flight segments, measurement streams.

Readers:

* `read_qualisys_tsv`: a Qualisys Track Manager 3D export (TSV): a header block of ``KEY<TAB>
  value`` lines (``NO_OF_FRAMES``, ``FREQUENCY``, ``MARKER_NAMES``, ...), then a column header
  ``Frame Time <name> X <name> Y <name> Z ...`` with named markers and unlabelled trajectories
  (empty names), in millimetres; a 0, 0, 0 triplet means "not tracked". The ball is the one
  unlabelled trajectory that is tracked in a frame (the named ones are static markers); frames
  where none or more than one is tracked count as not tracked.
* `read_csv_track`: a plain ``t,x,y,z`` CSV (s, m; an optional header line; empty or NaN
  positions are "not tracked").

Both give a `Recording` (times in s, positions in m, NaN rows where untracked) and refuse a
malformed file with an error naming its line.

Segmentation (`free_flights`): a sample is in free flight when the acceleration of a local
quadratic fit (a window of ``window`` s around it) is within ``tolerance`` of gravity
(vertically) and of zero (horizontally), and every sample of the window is tracked. Free-flight
segments are the maximal runs of such samples lasting at least ``min_duration``; each is
shrunk by half a window at both ends, where the fit window reaches into the impact or the
throwing hand. The fit's residual is well below a millimetre in flight, so an impact (a few
m/s of velocity change in milliseconds) or the hand's push shows at once.

`measurements`: a segment as the estimators get camera measurements: resampled at ``rate``
(150 Hz by default, linear interpolation between the recorded samples), with optional
Gaussian noise, as `BallMeasurement` values with capture = arrival time.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ballcatch.config import InputError
from ballcatch.perception.measurement import BallMeasurement
from ballcatch.robot.kinematics import Array

#: The highest recording rate accepted, Hz (motion capture runs at up to a few kHz).
MAX_FREQUENCY = 100_000.0


class RecordingError(InputError):
    """A malformed recording; the message names the file and the line."""


@dataclass(frozen=True)
class Recording:
    """A recorded ball track: times (n,) s, increasing; positions (n, 3) m, NaN where the ball
    was not tracked; source: the file."""

    times: Array
    positions: Array
    source: str = ""

    @property
    def tracked(self) -> Array:
        return np.all(np.isfinite(self.positions), axis=1)


@dataclass(frozen=True)
class Segment:
    """A free flight of a recording: samples [start, stop) of it; t0, t1 (s) its first and
    last sample times."""

    recording: Recording
    start: int
    stop: int

    @property
    def times(self) -> Array:
        return self.recording.times[self.start : self.stop]

    @property
    def positions(self) -> Array:
        return self.recording.positions[self.start : self.stop]

    @property
    def t0(self) -> float:
        return float(self.times[0])

    @property
    def t1(self) -> float:
        return float(self.times[-1])

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def position(self, t: float | Array) -> Array:
        """The recorded position, linearly interpolated, at time t (s): (3,) for a scalar t,
        (n, 3) for n times."""
        return np.stack([np.interp(t, self.times, self.positions[:, k]) for k in range(3)], -1)


def read_qualisys_tsv(path: str | Path) -> Recording:
    """Read a Qualisys TSV 3D export (module docstring)."""
    path = Path(path)
    lines = path.read_text().splitlines()
    header: dict[str, list[str]] = {}
    columns = None
    for number, line in enumerate(lines, start=1):
        fields = line.split("\t")
        if fields[0] == "Frame":
            columns, first_data = fields, number
            break
        if not fields[0].isupper():
            raise RecordingError(f"{path}:{number}: expected a header line KEY<TAB>value")
        header[fields[0]] = fields[1:]
    if columns is None:
        raise RecordingError(f"{path}: no column header line (starting with 'Frame')")
    try:
        frequency = float(header["FREQUENCY"][0])
    except (KeyError, IndexError, ValueError):
        raise RecordingError(f"{path}: header: FREQUENCY missing or not a number") from None
    if not (math.isfinite(frequency) and 0.0 < frequency <= MAX_FREQUENCY):
        raise RecordingError(
            f"{path}: header: FREQUENCY must be in (0, {MAX_FREQUENCY:g}] Hz, got {frequency:g}"
        )
    names = [c.strip() for c in columns[2:]]
    triplets = len(names) // 3
    if len(names) - 3 * triplets > 1 or any(
        not names[3 * k].endswith("X") or not names[3 * k + 2].endswith("Z")
        for k in range(triplets)
    ):
        raise RecordingError(f"{path}:{first_data}: expected Frame, Time and X Y Z triplets")
    unlabelled = [k for k in range(triplets) if names[3 * k].removesuffix("X").strip() == ""]
    if not unlabelled:
        raise RecordingError(f"{path}:{first_data}: no unlabelled trajectory (the ball)")
    times, positions = [], []
    for number, line in enumerate(lines[first_data:], start=first_data + 1):
        if not line.strip():
            continue
        fields = line.split("\t")
        try:
            values = [float(x) for x in fields[1 : 2 + 3 * triplets]]
        except ValueError:
            raise RecordingError(f"{path}:{number}: a value is not a number") from None
        if not all(math.isfinite(v) for v in values):
            raise RecordingError(f"{path}:{number}: values must be finite numbers")
        if len(values) < 1 + 3 * triplets:
            raise RecordingError(
                f"{path}:{number}: expected {2 + 3 * triplets} numbers, got {len(fields)}"
            )
        xyz = np.array(values[1:]).reshape(triplets, 3)[unlabelled]
        seen = np.any(xyz != 0.0, axis=1)
        times.append(values[0])
        positions.append(xyz[seen][0] / 1000.0 if seen.sum() == 1 else np.full(3, np.nan))
    times_array = np.array(times)
    if len(times_array) < 2 or np.any(np.diff(times_array) <= 0):
        raise RecordingError(f"{path}: times must increase (and there must be two frames)")
    expected = 1.0 / frequency
    if abs(np.median(np.diff(times_array)) - expected) > 0.01 * expected:
        raise RecordingError(f"{path}: frame times do not match FREQUENCY {frequency:g}")
    return Recording(times_array, np.array(positions), str(path))


def read_csv_track(path: str | Path) -> Recording:
    """Read a ``t,x,y,z`` CSV (s, m); an optional header line; empty or NaN = not tracked."""
    path = Path(path)
    times, positions = [], []
    with path.open(newline="") as handle:
        for number, row in enumerate(csv.reader(handle), start=1):
            if not row or not "".join(row).strip():
                continue
            if number == 1 and row[0].strip().lower() in ("t", "time", "t_capture"):
                continue
            if len(row) < 4:
                raise RecordingError(f"{path}:{number}: expected t,x,y,z, got {len(row)} fields")
            try:
                t = float(row[0])
                xyz = [float(x) if x.strip() else math.nan for x in row[1:4]]
            except ValueError:
                raise RecordingError(f"{path}:{number}: a value is not a number") from None
            if not math.isfinite(t):
                raise RecordingError(f"{path}:{number}: t must be a finite number")
            if any(math.isinf(x) for x in xyz):
                raise RecordingError(f"{path}:{number}: x, y, z must be finite (or empty/NaN)")
            times.append(t)
            positions.append(xyz)
    times_array = np.array(times)
    if len(times_array) < 2 or np.any(np.diff(times_array) <= 0):
        raise RecordingError(f"{path}: times must increase (and there must be two samples)")
    return Recording(times_array, np.array(positions, dtype=float), str(path))


def read_recording(path: str | Path) -> Recording:
    """`read_qualisys_tsv` for ``.tsv`` files, `read_csv_track` for ``.csv``."""
    suffix = Path(path).suffix.lower()
    try:
        if suffix == ".tsv":
            return read_qualisys_tsv(path)
        if suffix == ".csv":
            return read_csv_track(path)
    except UnicodeDecodeError as error:
        raise RecordingError(f"{path}: not a UTF-8 text file (byte {error.start})") from None
    raise RecordingError(f"{path}: expected a .tsv (Qualisys) or .csv (t,x,y,z) file")


def free_flights(
    recording: Recording,
    gravity: float = 9.81,
    window: float = 0.08,
    tolerance: float = 3.0,
    min_duration: float = 0.25,
) -> list[Segment]:
    """The free-flight segments of a recording (module docstring).

    Args:
        gravity: m/s^2.
        window: length of the local quadratic fit, s.
        tolerance: largest |a - g| of a free-flight sample, m/s^2 per axis.
        min_duration: shortest segment kept, s.
    """
    t, p = recording.times, recording.positions
    dt = float(np.median(np.diff(t)))
    half = max(2, round(0.5 * window / dt))
    tracked = recording.tracked
    n = len(t)
    ballistic = np.zeros(n, dtype=bool)
    g = np.array([0.0, 0.0, -gravity])
    for i in range(half, n - half):
        lo, hi = i - half, i + half + 1
        if not tracked[lo:hi].all():
            continue
        tau = t[lo:hi] - t[i]
        A = np.column_stack([np.ones_like(tau), tau, 0.5 * tau**2])
        coefficients, *_ = np.linalg.lstsq(A, p[lo:hi], rcond=None)
        ballistic[i] = np.all(np.abs(coefficients[2] - g) <= tolerance)
    segments = []
    i = 0
    while i < n:
        if not ballistic[i]:
            i += 1
            continue
        j = i
        while j < n and ballistic[j]:
            j += 1
        start, stop = i + half, j - half  # away from the impact or the hand
        if stop - start >= 2 and t[stop - 1] - t[start] >= min_duration:
            segments.append(Segment(recording, start, stop))
        i = j
    return segments


def measurements(
    segment: Segment,
    rate: float = 150.0,
    noise: float = 0.0,
    rng: np.random.Generator | None = None,
) -> list[BallMeasurement]:
    """The segment resampled at ``rate`` Hz from its first sample (linear interpolation), with
    Gaussian noise of ``noise`` m per axis; capture = arrival time."""
    if rate <= 0:
        raise ValueError(f"rate: must be > 0, got {rate}")
    times = np.arange(segment.t0, segment.t1 + 1e-9, 1.0 / rate)
    positions = segment.position(times)
    if noise > 0.0:
        positions = positions + (rng or np.random.default_rng(0)).normal(
            0.0, noise, positions.shape
        )
    return [
        BallMeasurement(seq=i, t_capture=float(t), t_arrival=float(t), position=p, quality=1.0)
        for i, (t, p) in enumerate(zip(times, positions, strict=True))
    ]
