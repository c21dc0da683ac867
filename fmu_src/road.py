"""Road profiles seen by the tires (paper eqs. 7-8).

Each profile returns the road height and its exact rate under the front and the rear
tire: ``(u_f, du_f, u_r, du_r)``. The functions are plain float code so that the pure
Python path and the numba kernel run the same source.

Profile roads (codes 2 and 3) are one track ``z(x)`` that both wheels run over:
``u_f(t) = z(x0 + V t)``, ``u_r(t) = z(x0 + V t - (L_f + L_r))``, rates ``V dz/dx``. Their
road data is ``r = (x0, V, wheelbase, 1/dx, n)`` with a table ``tab`` (a flat float array):
the ISO 8608 profile of :mod:`fmu_src.iso8608` (periodic, cubic Hermite between points
``dx`` apart, stored as one cubic per cell) or a measured profile read by :func:`read_road_file` (piecewise linear
between its samples).
"""
from __future__ import annotations

import math
import os
import stat
from dataclasses import dataclass

from ._jit import jitable

#: Integer codes of the road sources (the FMU's ``road`` variable).
ROAD_EXTERNAL = 0
ROAD_BUMP = 1
ROAD_ISO8608 = 2
ROAD_FILE = 3
#: Largest distance (m) along a profile road a wheel may be at: a double resolves 1.2e-7 m
#: there, 2.5e5 times finer than the ISO 8608 grid; at 1e17 m it resolves 16 m, and the
#: "road" is a few samples held for the whole run.
ROAD_DISTANCE_MAX = 1e9
#: Largest road file read: 10^7 samples are about 300 MB of CSV.
ROAD_FILE_MAX = 1 << 30


@jitable
def bump(t: float, h: float, omega: float, T: float, xi: float):
    """One full sine period of height ``h`` under the front tire, delayed by ``xi`` at the rear.

    ``u_f = h sin(omega t)`` for ``0 <= t <= T``, ``u_r = h sin(omega (t - xi))`` for
    ``xi <= t <= xi + T``, zero elsewhere; the rates are the exact derivatives (zero
    outside the bump).
    """
    if 0.0 <= t <= T:
        u_f = h * math.sin(omega * t)
        du_f = h * omega * math.cos(omega * t)
    else:
        u_f = 0.0
        du_f = 0.0
    tr = t - xi
    if 0.0 <= tr <= T:
        u_r = h * math.sin(omega * tr)
        du_r = h * omega * math.cos(omega * tr)
    else:
        u_r = 0.0
        du_r = 0.0
    return u_f, du_f, u_r, du_r


def bump_kinks(r) -> tuple[float, float, float, float]:
    """The times where the bump's road rates jump, from its road data ``r = (h, omega, T,
    xi, 0)``: the front wheel meets it (0) and leaves it (``T``), the rear wheel meets it
    (``xi``) and leaves it (``xi + T``)."""
    _, _, T, xi, _ = r
    return 0.0, T, xi, xi + T


def bump_constants(V: float, wavelength: float, L_f: float, L_r: float):
    """``(omega, T, xi)`` of the paper's bump for speed ``V`` and the wheelbase ``L_f + L_r``."""
    omega = 2.0 * math.pi * V / wavelength
    T = wavelength / V
    xi = (L_f + L_r) / V
    return omega, T, xi


@jitable
def linear(t: float, t0: float, u_f0: float, du_f: float, u_r0: float, du_r: float):
    """External road held as a line through its value and rate at the communication point ``t0``."""
    s = t - t0
    return u_f0 + du_f * s, du_f, u_r0 + du_r * s, du_r


@jitable
def periodic_hermite(tab, inv_dx: float, n: int, x: float):
    """Height and slope at ``x`` of a periodic cubic Hermite road (period ``n dx``).

    ``tab`` holds, per cell ``[k dx, (k+1) dx]``, the power-basis coefficients ``a, b, c, d``
    of the Hermite cubic through the heights and slopes at its ends (see
    :func:`fmu_src.iso8608.table`): ``z = a + tau (b + tau (c + tau d))`` with
    ``tau = x/dx - k``; the slope returned is its exact derivative. ``inv_dx = 1/dx``; ``n``
    is a power of two.
    """
    xi = x * inv_dx
    k = math.floor(xi)
    tau = xi - k
    # n is a power of two: a mask wraps negative and large k alike (two's complement),
    # cheaper than Python's modulo.
    i = 4 * (int(k) & (n - 1))
    a, b, c, d = tab[i], tab[i + 1], tab[i + 2], tab[i + 3]
    return a + tau * (b + tau * (c + tau * d)), (b + tau * (2.0 * c + 3.0 * tau * d)) * inv_dx


@jitable
def piecewise_linear(tab, inv_dx: float, n: int, x: float):
    """Height and slope at ``x`` of the samples ``tab = d_0, z_0, d_1, z_1, ...``.

    Linear between samples (the slope is the exact derivative, constant per interval);
    outside the samples the end value is held (the caller checks the range beforehand).
    ``inv_dx`` is one over the mean spacing: the first guess of the interval, exact for
    even spacing.
    """
    d0 = tab[0]
    if x <= d0:
        return tab[1], 0.0
    if x >= tab[2 * n - 2]:
        return tab[2 * n - 1], 0.0
    i = int((x - d0) * inv_dx)
    if i > n - 2:
        i = n - 2
    while tab[2 * i] > x:
        i -= 1
    while tab[2 * i + 2] < x:
        i += 1
    xa, za, xb, zb = tab[2 * i], tab[2 * i + 1], tab[2 * i + 2], tab[2 * i + 3]
    slope = (zb - za) / (xb - xa)
    return za + slope * (x - xa), slope


@jitable
def profile(road: int, r, tab, t: float):
    """Road ``(u_f, du_f, u_r, du_r)`` of a profile road at ``t``; ``r = (x0, V, wheelbase, 1/dx, n)``."""
    x0, V, wheelbase, inv_dx, n = r
    x = x0 + V * t
    if road == ROAD_ISO8608:
        z_f, s_f = periodic_hermite(tab, inv_dx, int(n), x)
        z_r, s_r = periodic_hermite(tab, inv_dx, int(n), x - wheelbase)
    else:
        z_f, s_f = piecewise_linear(tab, inv_dx, int(n), x)
        z_r, s_r = piecewise_linear(tab, inv_dx, int(n), x - wheelbase)
    return z_f, V * s_f, z_r, V * s_r


class RoadFileError(ValueError):
    """A road file cannot be used; the message names the file, the line and the problem."""


@dataclass(frozen=True)
class RoadFile:
    """A measured profile: distances (m, increasing) and heights (m), as read from CSV."""
    path: str
    distance: tuple[float, ...]
    height: tuple[float, ...]


def read_road_file(path: str) -> RoadFile:
    """Read a CSV road file with a header naming columns ``distance`` and ``height`` (MODEL.md (ride) 2)."""
    if not path:
        raise RoadFileError("road_file is empty: road = 3 needs a CSV file with columns "
                            "distance (m) and height (m)")
    try:
        # O_NONBLOCK: a FIFO is refused below instead of blocking the open
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise RoadFileError(f"road_file {path!r}: cannot be read ({e.strerror or e})") from None
    st = os.fstat(fd)
    problem = ("not a regular file" if not stat.S_ISREG(st.st_mode)  # /dev/zero: no end
               else f"{st.st_size} bytes, more than the {ROAD_FILE_MAX >> 20} MB a road file "
               f"may have" if st.st_size > ROAD_FILE_MAX else "")
    if problem:
        os.close(fd)
        raise RoadFileError(f"road_file {path!r}: {problem}")
    os.set_blocking(fd, True)
    with open(fd, "rb") as f:
        data = f.read(ROAD_FILE_MAX + 1)
    try:
        # utf-8-sig: a byte-order mark (Excel's "CSV UTF-8") is not part of the header
        lines = data.decode("utf-8-sig").splitlines()
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        column = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise RoadFileError(f"road_file {path!r} line {line}: byte {data[e.start]:#04x} at "
                            f"column {column} is not UTF-8 (save the file as UTF-8 CSV)") from None
    header = [c.strip().strip('"').lower() for c in (lines[0] if lines else "").split(",")]
    for name in ("distance", "height"):
        if name not in header:
            first = lines[0] if lines else ""
            # A spreadsheet in a comma-decimal locale writes ';' or tabs between columns.
            other = next((sep for sep in (";", "\t") if sep in first and "," not in first), "")
            hint = (f"; the header is separated by {other!r}: columns must be separated by "
                    f"commas" if other else "")
            raise RoadFileError(f"road_file {path!r} line 1: no column {name!r} in the header "
                                f"(need distance, height){hint}")
    i_d, i_h = header.index("distance"), header.index("height")
    distance, height = [], []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        try:
            d, z = float(cells[i_d]), float(cells[i_h])
        except (ValueError, IndexError):
            raise RoadFileError(f"road_file {path!r} line {number}: {line.strip()!r} does not "
                                f"hold two numbers distance, height") from None
        if not (math.isfinite(d) and math.isfinite(z)):
            raise RoadFileError(f"road_file {path!r} line {number}: non-finite value")
        if distance and d <= distance[-1]:
            raise RoadFileError(f"road_file {path!r} line {number}: distance {d:g} m does not "
                                f"increase (previous {distance[-1]:g} m)")
        distance.append(d)
        height.append(z)
    if len(distance) < 2:
        raise RoadFileError(f"road_file {path!r}: needs at least two samples, has {len(distance)}")
    return RoadFile(os.path.abspath(path), tuple(distance), tuple(height))
