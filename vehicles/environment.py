"""What the world does to a vehicle: wind (steady, Dryden turbulence, discrete gusts), and the GPS
receiver's noise and fix.

Pure models, seeded: a run with the same seed draws the same noise sequence on the same
simulated time grid, whatever the wall-clock speed.

Wind models share one protocol, `at(t_s, altitude_m=None, airspeed_mps=None) -> (n, e, d)`: the
velocity of the air in NED (m/s, where the air goes), asked once per physics step with
non-decreasing t_s. `altitude_m` is the height above the ground (the vehicle's -down),
`airspeed_mps` its speed through the air. Leaving either out (None) keeps the value last given
(0 at first), so a telemetry read of the current wind (`wind.at(t_s)`) never changes what the
physics sees. The interval (t_prev, t_s] is advanced with the conditions given *before* this
call (those at the start of the interval), so the sequence is the same whoever asks first.
`SteadyWind` ignores both and keeps its one-argument call.

Dryden turbulence (`DrydenTurbulence`), MIL-F-8785C §3.7 (atmospheric disturbances) / MIL-HDBK-1797
low-altitude model (h in ft, W20 = wind speed at 20 ft):
- intensities: sigma_w = 0.1 W20; sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4;
- scale lengths: L_w = h; L_u = L_v = h / (0.177 + 0.000823 h)^1.2;
- the relations hold for 10 ft <= h <= 1000 ft. Below 10 ft (3.05 m: on the ground, take-off,
  landing) the 10 ft values are held (the handbook's lower limit); above 1000 ft the 1000 ft
  values are held, where the relations reach isotropy (sigma_u = sigma_w, L = h = 1000 ft),
  instead of the handbook's interpolation to the medium/high-altitude model: the vehicles of this
  project fly below 300 m (project choice).
- W20 for the named levels (MIL-F-8785C §3.7, low-altitude intensities): light 15 kt, moderate
  30 kt, severe 45 kt.
- spectra: longitudinal first order, Phi_u = sigma_u^2 (2 L_u / pi V) / (1 + (L_u w / V)^2);
  lateral and vertical second order, Phi = sigma^2 (L / pi V)(1 + 3 (L w / V)^2)/(1 + (L w / V)^2)^2.
  Their autocorrelations are sigma^2 exp(-tau/T) (longitudinal) and
  sigma^2 exp(-tau/T)(1 - tau / 2T) (lateral, vertical), T = L / V (the tests check both).
- time series: Taylor's frozen turbulence, the spatial field swept past the vehicle at the
  advection speed V. Each component is the exact discretization of its shaping filter at the
  step actually taken (not Tustin or Euler): the longitudinal one is the Gauss-Markov recursion
  x' = a x + sigma sqrt(1 - a^2) n, a = exp(-dt/T); the second-order ones a two-state Jordan
  chain (1 / (1 + T s)^2 and 1 / (1 + T s)) with the exactly integrated process-noise covariance
  (Cholesky factor, two normals per step) and output sigma ((1 - sqrt3) z1 + sqrt3 z2), which is
  the Dryden transfer function (1 + sqrt3 T s)/(1 + T s)^2 scaled to variance sigma^2. The
  states are kept normalized (unit variance in steady state), so a change of altitude or speed
  changes the intensity and the time scale without a transient in the variance. The first
  sample is drawn from the stationary distribution (no start-up ramp).
- advection speed: V = max(airspeed, mean wind speed, 1 m/s). Dryden's L/V has no meaning for a
  hovering multicopter in still air (V -> 0 freezes the field and the spectrum's scale blows
  up). A vehicle holding position in a mean wind W sees the field swept past at W (and then its
  airspeed is W anyway); a vehicle drifting with the wind would see pure Taylor turbulence
  frozen, but low-altitude turbulence is produced by the mean wind's shear and its eddies change
  on a time comparable to L / W, so the mean wind is used as a lower bound; the 1 m/s floor
  (project choice) covers still air. The mean wind speed is the steady wind's magnitude, or W20
  when the steady wind is zero (the intensities presume a mean wind of W20 at 20 ft).
- axes: the handbook defines the low-altitude components along the mean wind: u along its
  horizontal direction (north when calm), v horizontal to its right, w down. We apply them so in
  NED, not in body axes. Since sigma_u = sigma_v at low altitude, the only difference for a
  vehicle flying across the wind is the spectral shape of the two horizontal components.
- one realization per vehicle (its own seed): the field is not correlated between vehicles
  (real ones a few metres apart with L_u of 20-150 m are strongly correlated), so the relative
  disturbance inside a formation is overstated; a conservative choice (project choice).
- parameters are refreshed when the altitude or the advection speed changed by more than 1 %
  (a logarithmic grid, deterministic); the filter coefficients are cached per (step, grid point).

Discrete gust (`DiscreteGust`), MIL-F-8785C §3.7 (discrete gust model): the "1-cosine" shape
v = (V_m / 2)(1 - cos(pi x / d_m)), which reaches V_m over the gust length d_m. We use it as a
full gust, 0 <= x <= 2 d_m, rising over d_m and falling back over the next d_m (the usual
design-gust form, e.g. FAR/CS 25.341's 1-cosine over twice the gradient distance; project
choice: a gust that ends. The ramp-and-hold form is a change of the steady wind).
Taken in time, not distance: v(t) = (peak / 2)(1 - cos(2 pi (t - t0) / D)) for t0 <= t <= t0 + D,
zero outside (a hovering multicopter covers no distance; D = 2 d_m / V for a vehicle at V). The
peak is a NED vector (amplitude and direction in one); `period_s` repeats it (Zhao 2012 §6.1: the
hangar's wall fans, up to about 1 m/s).

`WindField` adds steady + turbulence + gusts; `build_wind(steady, turbulence=..., gusts=...,
seed=...)` builds the cheapest model that does it (a bare SteadyWind when there is nothing else).
"""

from __future__ import annotations

import math
import random
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

FT_M = 0.3048
KT_MPS = 0.514444
# MIL-F-8785C §3.7 (low-altitude intensities): wind speed at 20 ft for light / moderate / severe turbulence.
TURBULENCE_W20_MPS = {"light": 15.0 * KT_MPS, "moderate": 30.0 * KT_MPS, "severe": 45.0 * KT_MPS}
DRYDEN_MIN_ALT_M = 10.0 * FT_M
DRYDEN_MAX_ALT_M = 1000.0 * FT_M
MIN_ADVECTION_SPEED_MPS = 1.0
_SQRT3 = math.sqrt(3.0)
_GRID_PER_E = 100.0  # parameter grid: 1 % steps in altitude and advection speed


def _finite_vec3(v, what: str) -> tuple[float, float, float]:
    if len(v) != 3:
        raise ValueError(f"{what} must have 3 components, got {len(v)}")
    out = (float(v[0]), float(v[1]), float(v[2]))
    if not all(math.isfinite(x) for x in out):
        raise ValueError(f"{what} must be finite, got {out}")
    return out


def check_nonnegative_fields(obj, *names: str) -> None:
    """ValueError naming the first of `names` (attributes of a spec) that is not a finite number >= 0."""
    for name in names:
        v = getattr(obj, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{type(obj).__name__}.{name} must be finite and >= 0, got {v!r}")


def check_positive_fields(obj, *names: str) -> None:
    """ValueError naming the first of `names` (attributes of a spec) that is not a finite number > 0."""
    for name in names:
        v = getattr(obj, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
            raise ValueError(f"{type(obj).__name__}.{name} must be finite and > 0, got {v!r}")


class WindModel(Protocol):
    """What the physics asks once per step (module docstring): the air's NED velocity, m/s."""

    def at(
        self, t_s: float, altitude_m: float | None = None, airspeed_mps: float | None = None
    ) -> tuple[float, float, float]: ...


@dataclass(frozen=True, slots=True)
class SteadyWind:
    """Uniform, constant wind: the velocity of the air in NED (m/s), i.e. where it blows TO."""

    velocity_ned_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def at(self, t_s: float, altitude_m: float | None = None, airspeed_mps: float | None = None):
        return self.velocity_ned_mps


class NormalStream:
    """Standard normal deviates from a seeded PCG64, drawn in blocks.

    random.gauss costs ~0.4 us a draw in CPython; a numpy block turned into a list costs ~25 ns a
    draw. The sequence depends only on the seed and the number of draws."""

    __slots__ = ("_rng", "_buf", "_i")
    BLOCK = 4096

    def __init__(self, seed: int, stream: int) -> None:
        self._rng = np.random.Generator(
            np.random.PCG64(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, stream]))
        )
        self._buf = self._rng.standard_normal(self.BLOCK).tolist()
        self._i = 0

    def take(self, n: int) -> list[float]:
        i = self._i
        if i + n > self.BLOCK:
            self._buf = self._rng.standard_normal(self.BLOCK).tolist()
            i = 0
        self._i = i + n
        return self._buf[i : i + n]

    def one(self) -> float:
        i = self._i
        if i >= self.BLOCK:
            self._buf = self._rng.standard_normal(self.BLOCK).tolist()
            i = 0
        self._i = i + 1
        return self._buf[i]


class NormalRows:
    """Rows of `width` standard normal deviates (a seeded PCG64, drawn in blocks): one `next()` per
    step for a model that needs a fixed number each step (cheaper than slicing a flat stream)."""

    __slots__ = ("_rng", "_width", "_rows", "_i")
    BLOCK = 1024

    def __init__(self, seed: int, stream: int, width: int) -> None:
        self._rng = np.random.Generator(
            np.random.PCG64(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, stream]))
        )
        self._width = width
        self._rows = self._rng.standard_normal((self.BLOCK, width)).tolist()
        self._i = 0

    def next(self) -> list[float]:
        i = self._i
        if i >= self.BLOCK:
            self._rows = self._rng.standard_normal((self.BLOCK, self._width)).tolist()
            i = 0
        self._i = i + 1
        return self._rows[i]


def _exp_moment(n: int, h: float) -> float:
    """integral_0^h u^n exp(-2u) du for n = 0, 1, 2 (series for small h: no cancellation)."""
    if h < 0.1:
        total, term, k = 0.0, 1.0, 0
        while k < 12:
            total += term * h ** (n + k + 1) / (n + k + 1)
            k += 1
            term *= -2.0 / k
        return total
    e = math.exp(-2.0 * h)
    if n == 0:
        return 0.5 * (1.0 - e)
    if n == 1:
        return 0.25 - (0.5 * h + 0.25) * e
    return 0.25 - (0.5 * h * h + 0.5 * h + 0.25) * e


def _first_order_coeffs(dt_s: float, t_s: float) -> tuple[float, float]:
    a = math.exp(-dt_s / t_s)
    return a, math.sqrt(max(0.0, 1.0 - a * a))


def _second_order_coeffs(dt_s: float, t_s: float) -> tuple[float, float, float, float, float]:
    """(e, h e, l11, l21, l22) of the normalized Jordan chain over one step of dt_s."""
    h = dt_s / t_s
    e = math.exp(-h)
    q11, q12, q22 = _exp_moment(2, h), _exp_moment(1, h), _exp_moment(0, h)
    l11 = math.sqrt(q11)
    l21 = q12 / l11 if l11 > 0.0 else 0.0
    l22 = math.sqrt(max(0.0, q22 - l21 * l21))
    return e, h * e, l11, l21, l22


def dryden_intensities_mps(altitude_m: float, wind_speed_20ft_mps: float) -> tuple[float, float, float]:
    """(sigma_u, sigma_v, sigma_w) of the MIL-F-8785C low-altitude model (altitude clamped)."""
    h_ft = min(max(altitude_m, DRYDEN_MIN_ALT_M), DRYDEN_MAX_ALT_M) / FT_M
    sigma_w = 0.1 * wind_speed_20ft_mps
    sigma_u = sigma_w / (0.177 + 0.000823 * h_ft) ** 0.4
    return sigma_u, sigma_u, sigma_w


def dryden_scale_lengths_m(altitude_m: float) -> tuple[float, float, float]:
    """(L_u, L_v, L_w) in metres of the MIL-F-8785C low-altitude model (altitude clamped)."""
    h_ft = min(max(altitude_m, DRYDEN_MIN_ALT_M), DRYDEN_MAX_ALT_M) / FT_M
    l_u = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2
    return l_u * FT_M, l_u * FT_M, h_ft * FT_M


class DrydenTurbulence:
    """Dryden low-altitude turbulence in NED (m/s), see the module docstring.

    `wind_speed_20ft_mps`: W20, or a level name ("light", "moderate", "severe").
    `mean_wind_ned_mps`: the steady wind it rides on (sets the u axis and the advection floor).
    """

    def __init__(
        self,
        wind_speed_20ft_mps: float | str,
        seed: int = 0,
        mean_wind_ned_mps: Sequence[float] = (0.0, 0.0, 0.0),
        min_advection_speed_mps: float = MIN_ADVECTION_SPEED_MPS,
    ) -> None:
        if isinstance(wind_speed_20ft_mps, str):
            try:
                wind_speed_20ft_mps = TURBULENCE_W20_MPS[wind_speed_20ft_mps]
            except KeyError:
                raise ValueError(
                    f"turbulence level {wind_speed_20ft_mps!r}: expected one of {sorted(TURBULENCE_W20_MPS)}"
                ) from None
        w20 = float(wind_speed_20ft_mps)
        if not (math.isfinite(w20) and w20 >= 0.0):
            raise ValueError(f"wind speed at 20 ft must be finite and >= 0, got {wind_speed_20ft_mps}")
        if not (math.isfinite(min_advection_speed_mps) and min_advection_speed_mps > 0.0):
            raise ValueError(f"min_advection_speed_mps must be > 0, got {min_advection_speed_mps}")
        mn, me, md = _finite_vec3(mean_wind_ned_mps, "mean_wind_ned_mps")
        self.wind_speed_20ft_mps = w20
        horizontal = math.hypot(mn, me)
        self._cos, self._sin = (mn / horizontal, me / horizontal) if horizontal > 1e-9 else (1.0, 0.0)
        mean = math.sqrt(mn * mn + me * me + md * md)
        self.min_advection_speed_mps = max(float(min_advection_speed_mps), mean if mean > 0.0 else w20)
        self._noise = NormalRows(seed, 0xD2D, 5)
        self._t_s: float | None = None
        # Conditions for the next interval, and the 1 % grid cell they fall in.
        self._alt_m = 0.0
        self._airspeed_mps = 0.0
        self._cell = (0.0, -1.0, 0.0, -1.0)  # h_lo, h_hi, v_lo, v_hi: empty, forces a lookup
        self._params_key: tuple[int, int] = (0, 0)
        self._sigma_u = self._sigma_w = 0.0
        self._t_u = self._t_w = 1.0
        self._set_conditions(0.0, 0.0)
        self._coeffs: dict = {}
        self._last_c_key: tuple[int, tuple[int, int]] | None = None
        self._last_c: tuple[float, ...] = ()
        n = self._noise.next()
        # Stationary start: z_u ~ N(0, 1); the Jordan chains' covariance [[1/4, 1/4], [1/4, 1/2]].
        self._zu = n[0]
        self._zv1, self._zv2 = 0.5 * n[1], 0.5 * (n[1] + n[2])
        self._zw1, self._zw2 = 0.5 * n[3], 0.5 * (n[3] + n[4])
        self._out = (0.0, 0.0, 0.0)

    def advection_speed_mps(self, airspeed_mps: float) -> float:
        """The speed at which the frozen field is swept past the vehicle (module docstring)."""
        return max(airspeed_mps, self.min_advection_speed_mps)

    @property
    def intensities_mps(self) -> tuple[float, float, float]:
        """(sigma_u, sigma_v, sigma_w) in use now."""
        return self._sigma_u, self._sigma_u, self._sigma_w

    @property
    def time_scales_s(self) -> tuple[float, float, float]:
        """(T_u, T_v, T_w) = L / V in use now."""
        return self._t_u, self._t_u, self._t_w

    def _set_conditions(self, altitude_m: float, airspeed_mps: float) -> None:
        """Intensities and time scales at (altitude, advection speed), on a logarithmic 1 % grid."""
        self._alt_m, self._airspeed_mps = altitude_m, airspeed_mps
        h = min(max(altitude_m, DRYDEN_MIN_ALT_M), DRYDEN_MAX_ALT_M)
        v = self.advection_speed_mps(airspeed_mps)
        h_lo, h_hi, v_lo, v_hi = self._cell
        if h_lo <= h < h_hi and v_lo <= v < v_hi:
            return
        kh, kv = round(math.log(h) * _GRID_PER_E), round(math.log(v) * _GRID_PER_E)
        half = 0.5 / _GRID_PER_E
        self._cell = (
            math.exp(kh / _GRID_PER_E - half),
            math.exp(kh / _GRID_PER_E + half),
            math.exp(kv / _GRID_PER_E - half),
            math.exp(kv / _GRID_PER_E + half),
        )
        h_grid, v_grid = math.exp(kh / _GRID_PER_E), math.exp(kv / _GRID_PER_E)
        self._sigma_u, _, self._sigma_w = dryden_intensities_mps(h_grid, self.wind_speed_20ft_mps)
        l_u, _, l_w = dryden_scale_lengths_m(h_grid)
        self._t_u, self._t_w = l_u / v_grid, l_w / v_grid
        self._params_key = (kh, kv)

    def _coefficients(self, dt_ns: int):
        key = (dt_ns, self._params_key)
        if key == self._last_c_key:
            return self._last_c
        c = self._coeffs.get(key)
        if c is None:
            if len(self._coeffs) > 4096:
                self._coeffs.clear()
            dt = dt_ns * 1e-9
            t_u, t_w = self._t_u, self._t_w
            c = _first_order_coeffs(dt, t_u) + _second_order_coeffs(dt, t_u) + _second_order_coeffs(dt, t_w)
            self._coeffs[key] = c
        self._last_c_key, self._last_c = key, c
        return c

    def at(self, t_s: float, altitude_m: float | None = None, airspeed_mps: float | None = None):
        last = self._t_s
        if last is None or t_s > last:
            if last is not None:
                # Exact discretization over the interval, with the conditions at its start.
                au, bu, ev, hev, v11, v21, v22, ew, hew, w11, w21, w22 = self._coefficients(
                    round((t_s - last) * 1e9)
                )
                n0, n1, n2, n3, n4 = self._noise.next()
                zu = au * self._zu + bu * n0
                z1, z2 = self._zv1, self._zv2
                zv1 = ev * z1 + hev * z2 + v11 * n1
                zv2 = ev * z2 + v21 * n1 + v22 * n2
                z1, z2 = self._zw1, self._zw2
                zw1 = ew * z1 + hew * z2 + w11 * n3
                zw2 = ew * z2 + w21 * n3 + w22 * n4
                self._zu, self._zv1, self._zv2, self._zw1, self._zw2 = zu, zv1, zv2, zw1, zw2
            elif not math.isfinite(t_s):
                raise ValueError(f"wind sampled at t = {t_s}")
            else:
                zu, zv1, zv2, zw1, zw2 = self._zu, self._zv1, self._zv2, self._zw1, self._zw2
            self._t_s = t_s
            su = self._sigma_u
            u = su * zu
            v = su * ((1.0 - _SQRT3) * zv1 + _SQRT3 * zv2)
            w = self._sigma_w * ((1.0 - _SQRT3) * zw1 + _SQRT3 * zw2)
            c, s = self._cos, self._sin
            self._out = (u * c - v * s, u * s + v * c, w)
        elif t_s < last:
            raise ValueError(f"wind sampled backwards in time: {t_s} after {last}")
        # The conditions now given hold for the next interval (see the module docstring).
        alt = self._alt_m if altitude_m is None or not math.isfinite(altitude_m) else altitude_m
        spd = (
            self._airspeed_mps
            if airspeed_mps is None or not math.isfinite(airspeed_mps)
            else abs(airspeed_mps)
        )
        if alt != self._alt_m or spd != self._airspeed_mps:
            self._set_conditions(alt, spd)
        return self._out


@dataclass(frozen=True, slots=True)
class DiscreteGust:
    """A 1-cosine gust (module docstring): zero before `start_s`, `peak_ned_mps` at
    start_s + duration_s / 2, zero again from start_s + duration_s; every `period_s` again if set."""

    peak_ned_mps: tuple[float, float, float]
    start_s: float
    duration_s: float
    period_s: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "peak_ned_mps", _finite_vec3(self.peak_ned_mps, "gust peak_ned_mps"))
        if not math.isfinite(self.start_s):
            raise ValueError(f"gust start_s must be finite, got {self.start_s}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0.0):
            raise ValueError(f"gust duration_s must be > 0, got {self.duration_s}")
        if self.period_s is not None and not (
            math.isfinite(self.period_s) and self.period_s >= self.duration_s
        ):
            raise ValueError(f"gust period_s must be >= duration_s ({self.duration_s}), got {self.period_s}")

    def factor(self, t_s: float) -> float:
        """The shape, 0..1, at t_s."""
        tau = t_s - self.start_s
        if tau < 0.0:
            return 0.0
        if self.period_s is not None:
            tau = math.fmod(tau, self.period_s)
        if tau >= self.duration_s:
            return 0.0
        return 0.5 * (1.0 - math.cos(2.0 * math.pi * tau / self.duration_s))

    def at(self, t_s: float, altitude_m: float | None = None, airspeed_mps: float | None = None):
        f = self.factor(t_s)
        n, e, d = self.peak_ned_mps
        return (f * n, f * e, f * d)


def parse_gust(text: str) -> DiscreteGust:
    """A gust from "START_S,DURATION_S,N,E,D[,PERIOD_S]" (the `--gust` command-line form):
    the peak is the NED vector (N, E, D) in m/s."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"gust {text!r}: expected START_S,DURATION_S,N,E,D[,PERIOD_S] (numbers)") from None
    if len(values) not in (5, 6):
        raise ValueError(
            f"gust {text!r}: expected START_S,DURATION_S,N,E,D[,PERIOD_S], got {len(values)} values"
        )
    period = values[5] if len(values) == 6 else None
    return DiscreteGust((values[2], values[3], values[4]), values[0], values[1], period)


class WindField:
    """Steady wind + optional Dryden turbulence + discrete gusts, one `at()` for the physics."""

    def __init__(
        self,
        steady_ned_mps: Sequence[float] = (0.0, 0.0, 0.0),
        turbulence: DrydenTurbulence | None = None,
        gusts: Sequence[DiscreteGust] = (),
    ) -> None:
        self.velocity_ned_mps = _finite_vec3(steady_ned_mps, "steady wind")
        self.turbulence = turbulence
        self.gusts = tuple(gusts)

    def at(self, t_s: float, altitude_m: float | None = None, airspeed_mps: float | None = None):
        n, e, d = self.velocity_ned_mps
        if self.turbulence is not None:
            tn, te, td = self.turbulence.at(t_s, altitude_m, airspeed_mps)
            n, e, d = n + tn, e + te, d + td
        for g in self.gusts:
            f = g.factor(t_s)
            if f != 0.0:
                gn, ge, gd = g.peak_ned_mps
                n, e, d = n + f * gn, e + f * ge, d + f * gd
        return (n, e, d)


def build_wind(
    steady_ned_mps: Sequence[float] = (0.0, 0.0, 0.0),
    turbulence: float | str | None = None,
    gusts: Sequence[DiscreteGust] = (),
    seed: int = 0,
):
    """The wind model for one vehicle.

    `turbulence`: None (none), W20 in m/s (0 is none), or "light" / "moderate" / "severe".
    `gusts`: DiscreteGust instances. `seed`: the vehicle's seed (its own realization).
    Nothing but a steady wind gives a SteadyWind (the cheapest, and the model of old runs).
    """
    steady = _finite_vec3(steady_ned_mps, "steady wind")
    turb = None
    if turbulence is not None and turbulence != 0.0:
        turb = DrydenTurbulence(turbulence, seed, mean_wind_ned_mps=steady)
    gusts = tuple(gusts)
    if turb is None and not gusts:
        return SteadyWind(steady)
    return WindField(steady, turb, gusts)


@dataclass(frozen=True, slots=True)
class GpsSpec:
    """A GPS receiver: white position and velocity noise per fix, fix rate and time to first fix.

    The sigmas are 1-sigma per axis (each horizontal axis, and vertical). Low-cost receivers of
    the Liao 2014 flight test: 1 m horizontal, 3 m vertical; velocity from Doppler is far better
    (0.1 m/s). Zero sigmas make a perfect receiver that still needs `fix_delay_s` to get a fix.
    """

    horizontal_sigma_m: float = 0.0
    vertical_sigma_m: float = 0.0
    velocity_sigma_mps: float = 0.0
    rate_hz: float = 5.0
    fix_delay_s: float = 3.0

    def __post_init__(self) -> None:
        # A NaN sigma would put NaN in every fix, a zero rate divide by zero in the receiver.
        check_nonnegative_fields(
            self, "horizontal_sigma_m", "vertical_sigma_m", "velocity_sigma_mps", "fix_delay_s"
        )
        check_positive_fields(self, "rate_hz")

    @property
    def noiseless(self) -> bool:
        return (
            self.horizontal_sigma_m == 0.0 and self.vertical_sigma_m == 0.0 and self.velocity_sigma_mps == 0.0
        )


@dataclass(frozen=True, slots=True)
class GpsFix:
    position_ned_m: tuple[float, float, float]
    velocity_ned_mps: tuple[float, float, float]


class GpsReceiver:
    """Samples fixes of the true state at the receiver rate, on simulated time."""

    def __init__(self, spec: GpsSpec, seed: int) -> None:
        self.spec = spec
        self._rng = random.Random(seed)
        self._period_s = 1.0 / spec.rate_hz
        self._next_fix_s = spec.fix_delay_s

    def has_fix(self, t_s: float) -> bool:
        return t_s >= self.spec.fix_delay_s

    def poll(self, t_s: float, position_ned_m, velocity_ned_mps) -> GpsFix | None:
        """A new fix if one is due at t_s, else None."""
        if t_s + 1e-9 < self._next_fix_s:
            return None
        while self._next_fix_s <= t_s + 1e-9:
            self._next_fix_s += self._period_s
        s = self.spec
        g = self._rng.gauss
        pos = (
            position_ned_m[0] + g(0.0, s.horizontal_sigma_m),
            position_ned_m[1] + g(0.0, s.horizontal_sigma_m),
            position_ned_m[2] + g(0.0, s.vertical_sigma_m),
        )
        vel = (
            velocity_ned_mps[0] + g(0.0, s.velocity_sigma_mps),
            velocity_ned_mps[1] + g(0.0, s.velocity_sigma_mps),
            velocity_ned_mps[2] + g(0.0, s.velocity_sigma_mps),
        )
        return GpsFix(pos, vel)
