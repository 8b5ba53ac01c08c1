"""Measured track profiles: a file of vertical level against distance (docs/model.md §3,
"Measured profiles"; campaign key ``irregularity.file``, docs/campaign.md).

A level file is UTF-8 text with two columns per line, distance [m] and vertical level [m],
**downward positive** (a positive level is a dip, the sign of the irregularity ξ in
docs/model.md §1), separated by commas, semicolons or white space; one header line (the first
non-blank line holding a field that is not a number) and ``#`` comment lines are allowed.
Distances must increase strictly; the spacing may vary. Every bad line is refused with its
line number (:class:`~taichi_rail.errors.ModelError` on ``irregularity.file``).

Between the samples the level is the not-a-knot cubic spline through them
(:class:`scipy.interpolate.CubicSpline`): fourth-order accurate for a smooth level, C², and
identical to the samples at the samples.
"""

from __future__ import annotations

import hashlib
import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ModelError
from .files import read_regular

KEY = "irregularity.file"
"""The campaign key every error of a level file names."""

MAX_FILE_BYTES = 200 * 2**20
"""Largest level file read [bytes] (about 8 million lines)."""

PLAUSIBLE_RMS = 0.05
"""Largest RMS [m] of a level about its linear fit that is read without a warning (poor
track has a few mm; a level in mm read as metres is 1000 times that)."""

SPACING_RANGE = (1e-4, 5.0)
"""The median sample spacing [m] a level file must have: a recording car samples every
0.1 to 1 m, and a spacing beyond 5 m resolves no wavelength the wheel-rail force responds
to (distances in mm read as metres give 250 m: sigma_P came out at 0.11 N, without a word;
1e300 m was accepted, sigma 0 and Np NaN)."""

VALUE_MAX = (1e7, 1e3)
"""Largest magnitude [m] of a distance and of a level: beyond them a file is not a track
survey in metres, and values near 1e300 overflowed in the spline (a scipy traceback)."""

MIN_POINTS = 32
"""Fewest samples a level file must have (a spline and a Welch segment of 16 points)."""

_SPLIT = {";": re.compile(r"\s*;\s*"), ",": re.compile(r"\s*,\s*")}


class _Where(str):
    """A file and line as the error's value, printed without extra quotes."""

    def __repr__(self) -> str:
        return str(self)


def _refuse(path: str, line: int | None, why: str) -> ModelError:
    where = f"{path!r} line {line}" if line is not None else repr(path)
    return ModelError(KEY, _Where(where), why)


@dataclass(frozen=True)
class MeasuredProfile:
    """A level file as read: samples, their line numbers, the file's SHA-256.

    Attributes
    ----------
    path: the file's absolute path (as a string). distance: sample distances [m], (n,),
    strictly increasing. level: vertical level [m], downward positive, (n,).
    lines: 1-based line number of each sample in the file, (n,). sha256: hex digest of the
    file's bytes (recorded in a result store so that a resume with a changed file is refused).
    """

    path: str
    distance: np.ndarray
    level: np.ndarray
    lines: np.ndarray
    sha256: str
    _spline: list = field(default_factory=list, repr=False, compare=False)

    @property
    def length(self) -> float:
        """Length covered by the samples, last minus first distance [m]."""
        return float(self.distance[-1] - self.distance[0])

    @property
    def median_spacing(self) -> float:
        """Median distance between consecutive samples [m]."""
        return float(np.median(np.diff(self.distance)))

    @property
    def name(self) -> str:
        """The file's name (without its folder)."""
        return Path(self.path).name

    def spline(self):
        """The not-a-knot cubic spline through the samples (built once)."""
        if not self._spline:
            from scipy.interpolate import CubicSpline

            self._spline.append(CubicSpline(self.distance, self.level, bc_type="not-a-knot"))
        return self._spline[0]

    def at(self, s: np.ndarray) -> np.ndarray:
        """Level [m] at distances ``s`` [m] measured from the first sample (the spline; its
        end polynomials a few grid steps beyond the ends)."""
        return self.spline()(self.distance[0] + np.asarray(s, dtype=float))

    def uniform(self, step: float | None = None) -> tuple[float, np.ndarray]:
        """The level on the uniform grid ``s_k = k * step`` from the first sample to the last
        (``step`` [m]: the median spacing by default); a uniformly spaced file is returned
        as it is. Returns ``(step [m], level [m] (n,))``."""
        h = self.median_spacing if step is None else float(step)
        d = np.diff(self.distance)
        if step is None and np.allclose(d, h, rtol=1e-9, atol=0.0):
            return h, self.level.copy()
        n = int(math.floor(self.length / h + 1e-9)) + 1
        return h, self.at(np.arange(n) * h)

    def warn_if_not_metres(self) -> None:
        """Warn when the level, after removing a linear fit, has an RMS above
        :data:`PLAUSIBLE_RMS`: track irregularity is millimetres, so such a file is most
        likely in mm (it must be in metres)."""
        s = self.distance - self.distance[0]
        rms = float(np.std(self.level - np.polyval(np.polyfit(s, self.level, 1), s)))
        if rms > PLAUSIBLE_RMS:
            warnings.warn(f"irregularity.file {self.path!r}: the level's RMS about a linear fit "
                          f"is {rms:.3g} m (more than {PLAUSIBLE_RMS:g} m): is it in mm? Levels "
                          "must be in metres, downward positive", stacklevel=2)

    def check_covers(self, needed: float, what: str) -> None:
        """Raise :class:`ModelError` unless the file is at least ``needed`` [m] long
        (``what`` says what needs it)."""
        if self.length < needed:
            raise _refuse(self.path, int(self.lines[-1]),
                          f"a profile at least {needed:.6g} m long ({what}); the file covers "
                          f"{self.length:.6g} m from line {int(self.lines[0])} to its last "
                          f"sample at line {int(self.lines[-1])}")


def _fields(text: str) -> list[str]:
    for sep, pattern in _SPLIT.items():
        if sep in text:
            return pattern.split(text)
    return text.split()


def _number(cell: str) -> float | None:
    try:
        return float(cell)
    except ValueError:
        return None


def parse_level_text(text: str, path: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distances [m], levels [m] and line numbers of the text of a level file (module doc).

    Raises
    ------
    ModelError
        On ``irregularity.file`` naming the file, the line and what is wrong: a line without
        exactly two fields, a cell that is not a number (after the header), a NaN or infinite
        value, a distance not above the one before, or fewer than :data:`MIN_POINTS` samples.
    """
    dist: list[float] = []
    lev: list[float] = []
    lines: list[int] = []
    header_allowed = True
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = _fields(line)
        values = [_number(c) for c in cells]
        if any(v is None for v in values):
            if header_allowed:
                header_allowed = False
                continue
            # the cell's position, never its text: the file may not be a level file at all
            # (a path typed wrong, or aimed at a file that is not the user's to show)
            bad = next(i for i, v in enumerate(values, start=1) if v is None)
            raise _refuse(path, number, f"two numbers per line, distance [m] and level [m] "
                          f"(cell {bad} is not a number; only the first line may be "
                          "a header)")
        header_allowed = False
        if len(values) != 2:
            raise _refuse(path, number, f"two columns, distance [m] and level [m] (this line "
                          f"has {len(values)}; separators: comma, semicolon or white space)")
        d, z = values
        if not (math.isfinite(d) and math.isfinite(z)):
            raise _refuse(path, number, "finite numbers (NaN or infinity found)")
        if abs(d) > VALUE_MAX[0] or abs(z) > VALUE_MAX[1]:
            raise _refuse(path, number, f"a distance within ±{VALUE_MAX[0]:g} m and a level "
                          f"within ±{VALUE_MAX[1]:g} m (metres in both columns)")
        if dist and d <= dist[-1]:
            word = "repeats" if d == dist[-1] else "decreases"
            raise _refuse(path, number, f"strictly increasing distances (distance {d:g} m "
                          f"{word} the {dist[-1]:g} m of line {lines[-1]})")
        dist.append(d)
        lev.append(z)
        lines.append(number)
    if len(dist) < MIN_POINTS:
        raise _refuse(path, lines[-1] if lines else None,
                      f"at least {MIN_POINTS} samples (distance, level) (found {len(dist)})")
    h = float(np.median(np.diff(dist)))
    lo, hi = SPACING_RANGE
    if not lo <= h <= hi:
        hint = " (distances in mm? they must be in metres)" if h > hi else ""
        raise _refuse(path, None, f"a median sample spacing in [{lo:g}, {hi:g}] m (found "
                      f"{h:.4g} m{hint})")
    return np.array(dist), np.array(lev), np.array(lines, dtype=np.int64)


def read_level_file(path: str | Path) -> MeasuredProfile:
    """Read and check a level file (module docstring) at ``path``.

    Raises
    ------
    ModelError
        On ``irregularity.file``: the file is missing or unreadable, larger than
        :data:`MAX_FILE_BYTES`, not UTF-8, or any line is bad (:func:`parse_level_text`).
    """
    p = Path(path)
    name = str(p)
    try:
        data = read_regular(p, MAX_FILE_BYTES)
    except OSError as exc:
        raise _refuse(name, None, f"a readable level file ({exc.strerror or type(exc).__name__})"
                      ) from None
    if len(data) > MAX_FILE_BYTES:
        raise _refuse(name, None, f"a level file of at most {MAX_FILE_BYTES} bytes")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise _refuse(name, line, f"UTF-8 text (byte {exc.start} is not)") from None
    distance, level, lines = parse_level_text(text, name)
    return MeasuredProfile(str(p.resolve()), distance, level, lines,
                           hashlib.sha256(data).hexdigest())
