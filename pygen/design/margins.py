"""Stability margins of the sampled loop, per axis, with an exact measurement delay.

The loop is the one that flies: the discrete controller ``Kd`` at ``dt`` and the
continuous plant (optionally through the inner loop of
``pygen.design.inner_loop``) sampled with a zero-order hold, the measurement
delay taken exactly. A delay ``d = m dt + r`` (``0 <= r < dt``) in front of a
zero-order hold gives

    x[k+1] = Phi x[k] + G0 u[k-m] + G1 u[k-m-1],
    G0 = int_0^{dt-r} e^{As} ds B,   G1 = e^{A(dt-r)} int_0^r e^{As} ds B,

so a fractional delay needs no Pade approximation here. A delay on the
measurement and one on the input are the same loop (``e^{-sd} I`` commutes with
the plant), so both are modelled on the input.

Per axis ``i`` the loop is broken at plant input ``i`` with the other loops
closed (``l_i = t_i / (1 - t_i)``, ``t_i`` the i-th diagonal entry of the input
complementary sensitivity); for the decoupled plant at hover that is the SISO
loop ``K_ii G_ii``. Reported per axis:

- the symmetric (balanced, skew 0) disk margin ``alpha = 1 / max |S_i - 1/2|``
  and its gain and phase margins ``(2 + alpha) / (2 - alpha)`` and
  ``2 atan(alpha / 2)`` (``control.disk_margins`` with ``skew = 0``);
- every gain crossover of ``l_i(e^{j w dt})`` below Nyquist with its phase
  margin, and the delay margin ``min PM_k / w_k``: exact for whole samples,
  where a delay is ``z^-m``;
- the critical extra delay: the smallest added input delay (whole or
  fractional samples) for which the exact sampled loop has a pole on or outside
  the unit circle, by bisection of its eigenvalues in a bracket around the
  delay margin (by scan when the bracket does not hold).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from pygen.core.config import VehicleSpec
from pygen.core.linearise import LinearPlant
from pygen.core.ss import SS
from pygen.design.inner_loop import with_bandwidth, with_inner_loop
from pygen.design.structure import Block, plant_blocks, sub_plant

__all__ = [
    "AxisMargins",
    "LoopMargins",
    "BandwidthSearch",
    "smallest_bandwidth",
    "sampled_plant",
    "sampled_loop",
    "sampled_radius",
    "loop_margins",
    "critical_delay",
    "delay_response",
    "decays",
    "disk_margin_from_alpha",
    "small_expm",
    "MAX_EXTRA_DELAY",
    "block_loop",
]

_N_GRID = 3000
_N_GRID_SEARCH = 800  # the bandwidth search needs only the disk margins' peak, refined locally
_W_MIN = 1e-3  # rad/s; the loops' integrators make |l| huge below this
_SCAN_STEPS_PER_SAMPLE = 8
MAX_EXTRA_DELAY = 2.0  # s: a loop that takes more than this is not limited by delay


@dataclass(frozen=True)
class AxisMargins:
    """Margins of one axis of the sampled loop (loop broken at that plant input)."""

    axis: str
    stable: bool  # the loop of this axis's block is stable; if not, every margin is zero
    disk_alpha: float
    disk_gain_margin: float  # factor: the loop tolerates gains in [1/g, g]
    disk_phase_margin_deg: float
    disk_freq: float  # rad/s where the disk margin is set
    crossovers: tuple[float, ...]  # rad/s, gain crossovers below Nyquist
    phase_margins_deg: tuple[float, ...]  # at each crossover, in [0, 360)
    delay_margin: float  # s, min over crossovers of PM / w (inf: no crossover)
    critical_delay: float  # s, exact: smallest extra input delay that destabilises the sampled loop


@dataclass(frozen=True)
class LoopMargins:
    """Margins of every axis of one sampled loop, and what the loop contains."""

    label: str  # e.g. "ideal plant" or "vehicle (inner loop, 20 ms delay)"
    inner_loop: bool
    delay: float  # s, measurement delay inside the loop
    stable: bool  # every axis's loop is stable
    spectral_radius: float  # largest |z| of the sampled loops
    axes: tuple[AxisMargins, ...]

    @property
    def worst_delay_margin(self) -> float:
        """Smallest delay margin over the axes, s."""
        return min(a.delay_margin for a in self.axes)

    @property
    def worst_disk_phase_margin_deg(self) -> float:
        """Smallest disk phase margin over the axes, deg."""
        return min(a.disk_phase_margin_deg for a in self.axes)


def disk_margin_from_alpha(alpha: float) -> tuple[float, float]:
    """(gain margin factor, phase margin deg) of the symmetric disk of size ``alpha``."""
    if alpha >= 2.0:
        return math.inf, 90.0
    return (2.0 + alpha) / (2.0 - alpha), math.degrees(2.0 * math.atan(alpha / 2.0))


def small_expm(M: np.ndarray) -> np.ndarray:
    """``e^M`` by scaling and squaring a degree-16 Taylor polynomial, in matrix products only.

    For the small hold matrices here this is as accurate as ``scipy.linalg.expm``
    (truncation below 1e-20 once ``||M / 2^s||_1 <= 1/4``); it exists because
    scipy's goes through LAPACK, and threaded OpenBLAS takes 10-20 ms per call on a
    5 x 5 matrix when the machine's cores are busy, which made the delay search slow.
    """
    norm = float(np.abs(M).sum(axis=0).max()) if M.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    X = M / 2.0**squarings
    E = np.eye(M.shape[0])
    term = np.eye(M.shape[0])
    for k in range(1, 17):
        term = term @ X / k
        E = E + term
    for _ in range(squarings):
        E = E @ E
    return E


@functools.lru_cache(maxsize=512)
def _hold_integrals_cached(a: bytes, b: bytes, n: int, m: int, t: float) -> tuple[np.ndarray, np.ndarray]:
    A = np.frombuffer(a).reshape(n, n)
    B = np.frombuffer(b).reshape(n, m)
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * t, B * t
    E = small_expm(M)
    E.setflags(write=False)  # shared by every caller of the cache
    return E[:n, :n], E[:n, n:]


def _hold_integrals(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{At}, int_0^t e^{As} ds B)`` from one matrix exponential (cached: the delay
    search asks for the same few fractions of a sample again and again)."""
    A = np.ascontiguousarray(A, dtype=float)
    B = np.ascontiguousarray(B, dtype=float)
    return _hold_integrals_cached(A.tobytes(), B.tobytes(), A.shape[0], B.shape[1], float(t))


def sampled_plant(plant: LinearPlant, dt: float, delays) -> SS:
    """Exact zero-order-hold sampling of ``plant`` with input ``j`` delayed by ``delays[j]`` s.

    States: the plant's, then per input the held values it still needs
    (``u_j[k-1] ... u_j[k-L_j]``). ``D`` is zero (the plant is strictly proper).
    """
    A, B, C = plant.A, plant.B, plant.C
    n, nu = B.shape
    Phi, _ = _hold_integrals(A, B, dt)
    lags, columns = [], []
    for j in range(nu):
        m = int(math.floor(delays[j] / dt + 1e-9))
        r = max(0.0, delays[j] - m * dt)
        if r < 1e-9 * dt:
            r = 0.0
        if r:
            Er, G0 = _hold_integrals(A, B, dt - r)
            G1 = Er @ _hold_integrals(A, B, r)[1]
            columns.append([(m, G0[:, [j]]), (m + 1, G1[:, [j]])])
        else:
            columns.append([(m, _hold_integrals(A, B, dt)[1][:, [j]])])
        lags.append(m + (1 if r else 0))
    n_hist = sum(lags)
    N = n + n_hist
    Ad = np.zeros((N, N))
    Bd = np.zeros((N, nu))
    Ad[:n, :n] = Phi
    offset = n
    for j in range(nu):
        L = lags[j]
        for lag, G in columns[j]:
            if lag == 0:
                Bd[:n, [j]] += G
            else:
                Ad[:n, [offset + lag - 1]] += G
        if L:
            Bd[offset, j] = 1.0  # history slot 0 holds u_j[k-1]
            for s in range(1, L):
                Ad[offset + s, offset + s - 1] = 1.0
        offset += L
    Cd = np.hstack([C, np.zeros((C.shape[0], n_hist))])
    return SS(Ad, Bd, Cd, np.zeros((C.shape[0], nu)))


def sampled_loop(Gd: SS, Kd: SS) -> np.ndarray:
    """State matrix of the sampled loop ``u = Kd (r - y)``, ``y = Gd u`` (D of Gd zero)."""
    A, B, C = Gd.A, Gd.B, Gd.C
    return np.block([[A - B @ Kd.D @ C, B @ Kd.C], [-Kd.B @ C, Kd.A]])


def _spectral_radius(Gd: SS, Kd: SS) -> float:
    return float(np.abs(np.linalg.eigvals(sampled_loop(Gd, Kd))).max())


def sampled_radius(plant: LinearPlant, Kd: SS, dt: float, delay: float) -> float:
    """Largest |z| of the sampled loop of ``plant`` and ``Kd`` with ``delay`` s on every input."""
    return _spectral_radius(sampled_plant(plant, dt, np.full(plant.B.shape[1], delay)), Kd)


def _zresp(sys: SS, w: np.ndarray, dt: float) -> np.ndarray:
    """Discrete frequency response at ``z = e^{j w dt}``, shape (len(w), ny, nu)."""
    z = np.exp(1j * np.asarray(w, dtype=float) * dt)
    if sys.nstates == 0:
        return np.broadcast_to(sys.D.astype(complex), (len(z),) + sys.D.shape).copy()
    M = z[:, None, None] * np.eye(sys.nstates) - sys.A
    return sys.C @ np.linalg.solve(M, np.broadcast_to(sys.B, (len(z),) + sys.B.shape)) + sys.D


def _axis_loop(Gd: SS, Kd: SS, dt: float, axis: int):
    """``w -> l_axis(e^{j w dt})``, the loop broken at plant input ``axis``, others closed."""

    def loop(w) -> np.ndarray:
        w = np.atleast_1d(np.asarray(w, dtype=float))
        L = _zresp(Kd, w, dt) @ _zresp(Gd, w, dt)  # input loop K G
        T = L @ np.linalg.inv(np.eye(L.shape[1]) + L)
        t = T[:, axis, axis]
        return t / (1.0 - t)

    return loop


def _disk(loop, w: np.ndarray) -> tuple[float, float]:
    """(alpha, frequency) of the symmetric disk margin: 1 / max |1/(1+l) - 1/2|, refined locally."""
    peak = np.abs(1.0 / (1.0 + loop(w)) - 0.5)
    k = int(np.argmax(peak))
    lo, hi = w[max(k - 1, 0)], w[min(k + 1, len(w) - 1)]
    fine = np.linspace(lo, hi, 201)
    fpeak = np.abs(1.0 / (1.0 + loop(fine)) - 0.5)
    j = int(np.argmax(fpeak))
    if fpeak[j] > peak[k]:
        return 1.0 / float(fpeak[j]), float(fine[j])
    return 1.0 / float(peak[k]), float(w[k])


def _crossovers(loop, w: np.ndarray) -> list[float]:
    mag = np.abs(loop(w)) - 1.0
    out = []
    for k in np.nonzero(np.sign(mag[:-1]) != np.sign(mag[1:]))[0]:
        out.append(float(brentq(lambda x: float(np.abs(loop(x))[0]) - 1.0, w[k], w[k + 1], xtol=1e-12)))
    return out


def _delay_shift(plant: LinearPlant, dt: float, delay: float, axis: int, extra: float) -> SS:
    delays = np.full(plant.B.shape[1], delay)
    delays[axis] += extra
    return sampled_plant(plant, dt, delays)


def critical_delay(plant: LinearPlant, Kd: SS, dt: float, delay: float, axis: int,
                   limit: float = MAX_EXTRA_DELAY, estimate: float | None = None) -> float:
    """Smallest extra delay on input ``axis`` that makes the exact sampled loop unstable
    (spectral radius >= 1), to 1e-6 s; ``inf`` if none up to ``limit`` s, 0 if already unstable.

    ``estimate`` (the crossovers' delay margin ``min PM_k / w_k``) replaces the scan when
    its bracket holds: a pole reaches the unit circle only where the loop broken at
    ``axis`` meets -1, which for whole samples of delay is exactly a crossover rotated by
    ``w tau`` and for fractional ones differs by the hold's interpolation (second order
    in ``w dt``). So the exact radius is checked below the estimate (at it minus a sample
    or 0.5 %, and half of that) and above it; the scan's step is found in that bracket by
    bisection and bisected as the scan would (same result); when the bracket does not
    hold, the scan runs as without an estimate. The scan costs one eigenvalue problem
    of a loop that grows by a state per sample of delay, per eighth of a sample: minutes
    at 1 ms.
    """
    def radius(extra: float) -> float:
        return _spectral_radius(_delay_shift(plant, dt, delay, axis, extra), Kd)

    if radius(0.0) >= 1.0:
        return 0.0
    if estimate is not None and estimate == math.inf:
        return math.inf
    step = dt / _SCAN_STEPS_PER_SAMPLE
    if estimate is not None and 0.0 < estimate < limit:
        width = max(dt, 0.005 * estimate)
        i, j = int(max(0.0, estimate - width) // step), int(math.ceil(min(limit, estimate + width) / step))
        if radius(i * step) < 1.0 and radius(0.5 * i * step) < 1.0 and radius(j * step) >= 1.0:
            while j - i > 1:  # the scan's step, found by bisection: the same result as the scan
                k = (i + j) // 2
                i, j = (k, j) if radius(k * step) < 1.0 else (i, k)
            return _bisect_radius(radius, i * step, j * step)
    lo = 0.0
    while lo < limit:
        hi = lo + step
        if radius(hi) >= 1.0:
            return _bisect_radius(radius, lo, hi)
        lo = hi
    return math.inf


def _bisect_radius(radius, lo: float, hi: float) -> float:
    """Bisect between a stable ``lo`` and an unstable ``hi`` extra delay to 1e-6 s."""
    while hi - lo > 1e-6:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


def delay_response(plant: LinearPlant, Kd: SS, dt: float, delay: float, axis: int,
                   extra: float, steps: int) -> np.ndarray:
    """Velocity of ``axis`` of the exact sampled loop (zero reference) from a unit initial
    velocity on that axis, with ``extra`` s of delay added on that axis's input."""
    Gd = _delay_shift(plant, dt, delay, axis, extra)
    Acl = sampled_loop(Gd, Kd)
    x = np.zeros(Acl.shape[0])
    x[: plant.A.shape[0]] = np.linalg.pinv(plant.C)[:, axis]
    c = np.concatenate([Gd.C[axis], np.zeros(Kd.nstates)])
    y = np.empty(steps)
    for k in range(steps):
        y[k] = c @ x
        x = Acl @ x
    return y


def decays(y: np.ndarray) -> bool:
    """True when the response's envelope shrinks: the peak of the last fifth is below the
    peak of the second fifth (the first fifth holds the initial transient)."""
    n = len(y) // 5
    return float(np.abs(y[-n:]).max()) < float(np.abs(y[n : 2 * n]).max())


def _connected_states(K: SS, axes: tuple[int, ...]) -> list[int]:
    """Controller states that the inputs or outputs of ``axes`` reach through ``K.A``'s sparsity."""
    touch = (np.abs(K.B[:, list(axes)]).sum(axis=1) + np.abs(K.C[list(axes), :]).sum(axis=0)) > 0
    keep = set(np.nonzero(touch)[0].tolist())
    while keep:
        k = sorted(keep)
        linked = np.abs(K.A[:, k]).sum(axis=1) + np.abs(K.A[k, :]).sum(axis=0)
        grown = keep | set(np.nonzero(linked)[0].tolist())
        if grown == keep:
            break
        keep = grown
    return sorted(keep)


def block_loop(plant: LinearPlant, Kd: SS, block: Block) -> tuple[LinearPlant, SS]:
    """The plant and controller of one decoupled block (its axes, and the states they reach)."""
    a = list(block.axes)
    k = _connected_states(Kd, block.axes)
    Ks = SS(Kd.A[np.ix_(k, k)], Kd.B[np.ix_(k, a)], Kd.C[np.ix_(a, k)], Kd.D[np.ix_(a, a)])
    return sub_plant(plant, block), Ks


def _axis_margins(plant: LinearPlant, Kd: SS, dt: float, delay: float, axis: int, w: np.ndarray,
                  exact: bool, name: str) -> AxisMargins:
    Gd = sampled_plant(plant, dt, np.full(plant.B.shape[1], delay))
    loop = _axis_loop(Gd, Kd, dt, axis)
    alpha, w_disk = _disk(loop, w)
    gm, pm = disk_margin_from_alpha(alpha)
    wc = _crossovers(loop, w) if exact else []
    pms = [math.degrees(float(np.angle(loop(x))[0]) + math.pi) % 360.0 for x in wc]
    dms = [math.radians(p) / x for p, x in zip(pms, wc)]
    return AxisMargins(
        axis=name,
        stable=True,
        disk_alpha=alpha,
        disk_gain_margin=gm,
        disk_phase_margin_deg=pm,
        disk_freq=w_disk,
        crossovers=tuple(wc),
        phase_margins_deg=tuple(pms),
        delay_margin=(min(dms) if dms else math.inf) if exact else math.nan,
        critical_delay=critical_delay(plant, Kd, dt, delay, axis,
                                      estimate=min(dms) if dms else math.inf) if exact else math.nan,
    )


def _unstable_axis(name: str) -> AxisMargins:
    return AxisMargins(name, False, 0.0, 1.0, 0.0, 0.0, (), (), 0.0, 0.0)


def loop_margins(plant: LinearPlant, Kd: SS, dt: float, delay: float = 0.0, label: str = "",
                 inner_loop: bool = False, exact: bool = True,
                 axes: tuple[int, ...] | None = None) -> LoopMargins:
    """Margins of every axis (or of ``axes``) of the sampled loop of ``plant`` (continuous; any
    inner loop already in series) and ``Kd`` at ``dt`` with ``delay`` s of measurement delay.

    The loop is split into the blocks the plant leaves decoupled
    (:func:`pygen.design.structure.plant_blocks`, with the controller states each
    block's axes reach); an axis whose block loop is unstable has no margins (every
    figure zero, ``stable`` false), the others are measured as usual. ``exact = False``
    gives the disk margins alone (no crossovers; delay margins ``nan``), for the
    bandwidth search.
    """
    nu = plant.B.shape[1]
    wanted = tuple(range(nu)) if axes is None else axes
    names = "xyz" if nu == 3 else [str(a) for a in range(nu)]
    n_grid = _N_GRID if exact else _N_GRID_SEARCH
    w = np.logspace(math.log10(_W_MIN), math.log10(math.pi / dt * (1 - 1e-6)), n_grid)
    found: dict[int, AxisMargins] = {}
    radius = 0.0
    for block in plant_blocks(plant):
        if not set(block.axes) & set(wanted):
            continue
        sub, Ks = block_loop(plant, Kd, block)
        r = _spectral_radius(sampled_plant(sub, dt, np.full(len(block.axes), delay)), Ks)
        radius = max(radius, r)
        for i, a in enumerate(block.axes):
            if a in wanted:
                found[a] = (_axis_margins(sub, Ks, dt, delay, i, w, exact, names[a]) if r < 1.0
                            else _unstable_axis(names[a]))
    stable = all(m.stable for m in found.values())
    return LoopMargins(label, inner_loop, delay, stable, radius, tuple(found[a] for a in wanted))


@dataclass(frozen=True)
class BandwidthSearch:
    """Smallest attitude bandwidth at which every axis keeps a disk phase margin."""

    required_phase_deg: float
    bandwidth: float  # rad/s, smallest that keeps the margin; inf when none in the range does
    bandwidth_max: float  # rad/s, top of the band of passing bandwidths that starts there (500: the range's top)
    at_floor: bool  # the lowest bandwidth searched already keeps the margin
    note: str  # why nothing was found, or ""


_BW_RANGE = (0.5, 500.0)  # rad/s, the range config accepts for vehicle.attitude_bandwidth
_BW_GRID = 25  # a factor 1.33 between points, then bisection


def smallest_bandwidth(plant: LinearPlant, vehicle: VehicleSpec, Kd: SS, dt: float,
                       required_deg: float) -> BandwidthSearch:
    """Lowest ``vehicle.attitude_bandwidth`` (all else as in ``vehicle``) for which the sampled
    loop through the inner loop, with ``vehicle.delay``, keeps a symmetric disk phase margin of
    ``required_deg`` on every axis.

    A geometric grid over the config's range (plus the configured bandwidth), then
    bisection (to 0.1 %) between the lowest passing point and the failing one below it. The band need not reach the top:
    a controller designed for a slow attitude loop can lose margin on a much faster one,
    so the top of the passing band is reported too. The vertical axis does not see the
    attitude loop: when it misses the margin no bandwidth helps.
    """
    z = loop_margins(with_inner_loop(plant, vehicle), Kd, dt, vehicle.delay, exact=False, axes=(2,)).axes[0]
    if z.disk_phase_margin_deg < required_deg:
        return BandwidthSearch(required_deg, math.inf, math.inf, False,
                               f"z keeps only {z.disk_phase_margin_deg:.1f} deg (motor lag and delay), "
                               "at any attitude bandwidth")

    def passes(bw: float) -> bool:
        m = loop_margins(with_inner_loop(plant, with_bandwidth(vehicle, bw)), Kd, dt, vehicle.delay,
                         exact=False, axes=(0, 1))
        return m.worst_disk_phase_margin_deg >= required_deg

    # the configured bandwidth is always tried: a design for it may pass only near it
    grid = np.unique(np.append(np.geomspace(*_BW_RANGE, _BW_GRID), vehicle.attitude_bandwidth))
    ok = [passes(bw) for bw in grid]
    if not any(ok):
        return BandwidthSearch(required_deg, math.inf, math.inf, False,
                               f"x/y miss it at {len(grid)} bandwidths from {grid[0]:g} to {grid[-1]:g} rad/s, "
                               f"{vehicle.attitude_bandwidth:g} among them")
    k = ok.index(True)
    top = k
    while top + 1 < len(grid) and ok[top + 1]:
        top += 1
    high = _edge(passes, float(grid[top]), float(grid[top + 1])) if top + 1 < len(grid) else float(grid[top])
    if k == 0:
        return BandwidthSearch(required_deg, float(grid[0]), high, True, "")
    return BandwidthSearch(required_deg, _edge(passes, float(grid[k]), float(grid[k - 1])), high, False, "")


def _edge(passes, good: float, bad: float) -> float:
    """Bisect (geometrically, to 0.1 %) between a passing and a failing bandwidth; the last passing one."""
    while max(good, bad) / min(good, bad) > 1.001:
        mid = math.sqrt(good * bad)
        good, bad = (mid, bad) if passes(mid) else (good, mid)
    return good
