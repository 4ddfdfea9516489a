"""Evaluation of a run as railway practice does it, and the statistics that rank designs over irregularity seeds.

Per panel: the wheel-rail vertical force raw, its P1 (raw maximum near a load transfer) and P2 (maximum after
the P2 low-pass), its maxima after the standards' force filters, the wheel unloading rate raw and filtered; the
car-body acceleration raw, band-limited and comfort-weighted. The filters and limits come from one data file
(padopt/data/evaluation/default.toml, load_evaluation). Zero-phase filters run over complete records (the
whole run of one wheel), which are then cut to the panels. Units: SI inside; kN and m/s^2 in the results.
"""
from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import scipy.signal as ss
from scipy import stats

from padopt.dynamics.results import SimulationResult
from padopt.dynamics.schedule import SLOTS_PER_WHEEL
from padopt.errors import InputError

ZERO_PHASE_GAIN_AT_CUTOFF = 1 / math.sqrt(2)
RESERVED_NAMES = ("raw", "P1", "P2", "near_transfer")
WEIGHTING_KEYS = ("f1_Hz", "f2_Hz", "f3_Hz", "f4_Hz", "Q4", "f5_Hz", "Q5", "f6_Hz", "Q6", "K")


def evaluation_file() -> Path:
    return Path(str(resources.files("padopt") / "data" / "evaluation" / "default.toml"))


# ----------------------------------------------------------------------------------------------------------
# Settings
# ----------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LowPass:
    """A zero-phase low-pass: name, -3 dB cut-off (Hz), order of the zero-phase response (even)."""

    name: str
    cutoff_Hz: float
    order: int


@dataclass(frozen=True)
class Weighting:
    """An ISO 2631-1 Annex A frequency weighting (Hz, quality factors, gain K); f3 / f5 / f6 None: absent."""

    name: str
    f1_Hz: float
    f2_Hz: float
    f3_Hz: float | None
    f4_Hz: float | None
    Q4: float | None
    f5_Hz: float | None
    Q5: float | None
    f6_Hz: float | None
    Q6: float | None
    K: float = 1.0


@dataclass(frozen=True)
class Limit:
    """A limit of one metric: value in the metric's unit, or (force metrics) the static wheel load plus
    above_static_kN; where it comes from."""

    metric: str
    value: float | None
    above_static_kN: float | None
    source: str

    def value_for(self, static_kN: float) -> float:
        return self.value if self.value is not None else static_kN + self.above_static_kN


@dataclass(frozen=True)
class EvaluationSettings:
    """Everything load_evaluation reads: P1 window (ms) and transfer share, the P2 low-pass, the force
    filters, the unloading-rate filter name, the car-body band (Hz, order), the comfort weighting, the limits;
    the file and a digest of its contents."""

    p1_window_ms: float
    transfer_share: float
    p2: LowPass
    force_filters: tuple[LowPass, ...]
    unloading_filter: str
    carbody_band_Hz: tuple[float, float]
    carbody_band_order: int
    comfort: Weighting
    limits: tuple[Limit, ...]
    source: str
    digest: str


def _number(table: dict, key: str, where: str, label: str, *, required: bool = True, upper: float | None = None):
    """A finite number > 0 (and <= upper) from table[key]; None if absent and not required."""
    if key not in table:
        if required:
            raise InputError("missing", source=label, entry=f"{where}.{key}")
        return None
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
        raise InputError(f"must be a finite number > 0, got {v!r}", source=label, entry=f"{where}.{key}")
    if upper is not None and v > upper:
        raise InputError(f"must be <= {upper:g}, got {v!r}", source=label, entry=f"{where}.{key}")
    return float(v)


def _order(table: dict, where: str, label: str) -> int:
    v = table.get("order")
    if isinstance(v, bool) or not isinstance(v, int) or v < 2 or v % 2 or v > 16:
        raise InputError(f"must be an even whole number 2..16 (the zero-phase order), got {v!r}", source=label,
                         entry=f"{where}.order")
    return v


def _table(data: dict, key: str, label: str) -> dict:
    t = data.get(key)
    if not isinstance(t, dict):
        raise InputError("missing or not a table", source=label, entry=key)
    return t


def _weighting(t: dict, label: str) -> Weighting:
    values = {k: _number(t, k, "comfort", label, required=k in ("f1_Hz", "f2_Hz", "K")) for k in WEIGHTING_KEYS}
    for f, q in (("f4_Hz", "Q4"), ("f5_Hz", "Q5"), ("f6_Hz", "Q6")):
        if (values[f] is None) != (values[q] is None):
            raise InputError(f"{f} and {q} go together", source=label, entry="comfort")
    if (values["f5_Hz"] is None) != (values["f6_Hz"] is None):
        raise InputError("f5_Hz and f6_Hz go together (the upward step)", source=label, entry="comfort")
    if values["f3_Hz"] is not None and values["f4_Hz"] is None:
        raise InputError("f3_Hz needs f4_Hz (the acceleration-velocity transition)", source=label, entry="comfort")
    if not values["f1_Hz"] < values["f2_Hz"]:
        raise InputError("f1_Hz must be below f2_Hz", source=label, entry="comfort")
    return Weighting(str(t.get("name", "W")), **values)


def _limits(data: dict, label: str) -> tuple[Limit, ...]:
    out = []
    for metric, t in data.get("limits", {}).items():
        where = f"limits.{metric}"
        if not isinstance(t, dict) or ("value" in t) == ("above_static_kN" in t):
            raise InputError("must be a table with either value or above_static_kN", source=label, entry=where)
        out.append(Limit(metric, _number(t, "value", where, label, required=False),
                         _number(t, "above_static_kN", where, label, required=False), str(t.get("source", ""))))
    return tuple(out)


def _force_filters(data: dict, label: str) -> tuple[LowPass, ...]:
    filters = data.get("force_filter", [])
    if not isinstance(filters, list):
        raise InputError("must be an array of tables [[force_filter]]", source=label, entry="force_filter")
    out = []
    for i, t in enumerate(filters):
        where = f"force_filter[{i}]"
        name = t.get("name") if isinstance(t, dict) else None
        if not isinstance(name, str) or not name.isidentifier() or name in RESERVED_NAMES:
            raise InputError(f"needs a name that is an identifier (not {', '.join(RESERVED_NAMES)}), got "
                             f"{name!r}", source=label,
                             entry=f"{where}.name")
        if any(f.name == name for f in out):
            raise InputError(f"name '{name}' used twice", source=label, entry=f"{where}.name")
        out.append(LowPass(name, _number(t, "cutoff_Hz", where, label), _order(t, where, label)))
    return tuple(out)


def load_evaluation(path: str | Path | None = None) -> EvaluationSettings:
    """The evaluation data file (default: padopt/data/evaluation/default.toml), checked: every number finite
    and > 0, shares <= 1, orders even, the band and the weighting's frequencies in order, the unloading filter
    one of the force filters; InputError names the file and the entry."""
    path = Path(path) if path is not None else evaluation_file()
    label = path.name
    try:
        raw = path.read_bytes()
        data = tomllib.loads(raw.decode())
    except FileNotFoundError:
        raise InputError(f"file not found ({path})", source=label) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"not valid TOML: {error}", source=label) from None
    p1, p2 = _table(data, "p1", label), _table(data, "p2", label)
    band, unloading = _table(data, "carbody_band", label), _table(data, "unloading", label)
    filters = _force_filters(data, label)
    if unloading.get("filter") not in {f.name for f in filters}:
        raise InputError(f"must name a [[force_filter]] ({', '.join(f.name for f in filters)}), got "
                         f"{unloading.get('filter')!r}", source=label, entry="unloading.filter")
    low, high = _number(band, "low_Hz", "carbody_band", label), _number(band, "high_Hz", "carbody_band", label)
    if not low < high:
        raise InputError("low_Hz must be below high_Hz", source=label, entry="carbody_band")
    return EvaluationSettings(
        _number(p1, "window_ms", "p1", label, upper=100.0), _number(p1, "transfer_share", "p1", label, upper=1.0),
        LowPass("P2", _number(p2, "cutoff_Hz", "p2", label), _order(p2, "p2", label)), filters,
        unloading["filter"], (low, high), _order(band, "carbody_band", label),
        _weighting(_table(data, "comfort", label), label), _limits(data, label), str(path),
        hashlib.sha1(raw).hexdigest()[:16])


# ----------------------------------------------------------------------------------------------------------
# Filters
# ----------------------------------------------------------------------------------------------------------
def _check_nyquist(freq_Hz: float, fs: float, what: str) -> None:
    if not freq_Hz < 0.45 * fs:
        raise InputError(f"{freq_Hz:g} Hz is too close to the record's Nyquist frequency ({fs / 2:g} Hz)",
                         entry=what)


def lowpass_sos(cutoff_Hz: float, order: int, fs: float) -> np.ndarray:
    """One pass (SOS) of a zero-phase Butterworth low-pass of `order` (even): order/2 poles with the cut-off
    moved so that the two-pass gain at cutoff_Hz is 1/sqrt(2); fs in Hz. Use with zero_phase()."""
    n = order // 2
    _check_nyquist(cutoff_Hz, fs, "cutoff_Hz")
    f0 = cutoff_Hz / (math.sqrt(2) - 1) ** (1 / (2 * n))
    return ss.butter(n, min(f0, 0.49 * fs), btype="low", fs=fs, output="sos")


def highpass_sos(cutoff_Hz: float, order: int, fs: float) -> np.ndarray:
    """One pass of a zero-phase Butterworth high-pass (as lowpass_sos, edge moved down)."""
    n = order // 2
    _check_nyquist(cutoff_Hz, fs, "cutoff_Hz")
    return ss.butter(n, cutoff_Hz * (math.sqrt(2) - 1) ** (1 / (2 * n)), btype="high", fs=fs, output="sos")


def bandpass_sos(low_Hz: float, high_Hz: float, order: int, fs: float) -> np.ndarray:
    """One pass of a zero-phase band-pass: the high-pass at low_Hz and the low-pass at high_Hz in cascade."""
    return np.vstack([highpass_sos(low_Hz, order, fs), lowpass_sos(high_Hz, order, fs)])


def zero_phase(signal: np.ndarray, sos: np.ndarray) -> np.ndarray:
    """The complete record filtered forwards and backwards (scipy.signal.sosfiltfilt): zero phase, gain
    |H|^2 of the one-pass sos. The record runs along the first axis: a signal (n,) or one per column (n, k)."""
    return ss.sosfiltfilt(sos, np.asarray(signal, float), axis=0)


def zero_phase_gain(sos: np.ndarray, f_Hz, fs: float) -> np.ndarray:
    """The design gain |H(f)|^2 of zero_phase() with the one-pass sos at f (Hz)."""
    _, h = ss.sosfreqz(sos, worN=np.atleast_1d(np.asarray(f_Hz, float)), fs=fs)
    return np.abs(h) ** 2


def _quadratic_roots(a2: float, a1: float, a0: float) -> np.ndarray:
    return np.roots([a2, a1, a0])


def weighting_zpk(w: Weighting) -> tuple[np.ndarray, np.ndarray, float]:
    """The analogue weighting of ISO 2631-1 Annex A as (zeros, poles, gain) in rad/s: band limiting (2-pole
    Butterworth high-pass f1 and low-pass f2), acceleration-velocity transition (1 + s/w3)/(1 + s/(Q4 w4) +
    s^2/w4^2), upward step (1 + s/(Q5 w5) + s^2/w5^2)/(1 + s/(Q6 w6) + s^2/w6^2) (w5/w6)^2, times K."""
    tau = 2 * np.pi
    w1, w2 = tau * w.f1_Hz, tau * w.f2_Hz
    zeros = [0.0, 0.0]
    poles = list(_quadratic_roots(1, math.sqrt(2) * w1, w1 ** 2)) + list(_quadratic_roots(1, math.sqrt(2) * w2, w2 ** 2))
    gain = w2 ** 2 * w.K
    if w.f4_Hz is not None:
        w4 = tau * w.f4_Hz
        poles += list(_quadratic_roots(1, w4 / w.Q4, w4 ** 2))
        gain *= w4 ** 2
        if w.f3_Hz is not None:
            w3 = tau * w.f3_Hz
            zeros.append(-w3)
            gain /= w3
    if w.f5_Hz is not None:
        w5, w6 = tau * w.f5_Hz, tau * w.f6_Hz
        zeros += list(_quadratic_roots(1, w5 / w.Q5, w5 ** 2))
        poles += list(_quadratic_roots(1, w6 / w.Q6, w6 ** 2))
    return np.array(zeros, complex), np.array(poles, complex), float(gain)


def weighting_gain(w: Weighting, f_Hz) -> np.ndarray:
    """|W(j 2 pi f)| of the analogue weighting (the design response) at f (Hz)."""
    z, p, k = weighting_zpk(w)
    s = 2j * np.pi * np.atleast_1d(np.asarray(f_Hz, float))
    h = k * np.prod(s[:, None] - z[None, :], axis=1) / np.prod(s[:, None] - p[None, :], axis=1)
    return np.abs(h)


def weighting_sos(w: Weighting, fs: float) -> np.ndarray:
    """The weighting as a digital filter (SOS) by the bilinear transform at fs (Hz)."""
    _check_nyquist(w.f2_Hz, fs, "comfort.f2_Hz")
    z, p, k = ss.bilinear_zpk(*weighting_zpk(w), fs)
    return ss.zpk2sos(z, p, k)


def weighted(signal: np.ndarray, sos: np.ndarray) -> np.ndarray:
    """The record weighted causally from rest (scipy.signal.sosfilt, zero initial state)."""
    return ss.sosfilt(sos, np.asarray(signal, float))


# ----------------------------------------------------------------------------------------------------------
# P1, P2
# ----------------------------------------------------------------------------------------------------------
def transfer_steps(share: np.ndarray, threshold: float) -> np.ndarray:
    """The steps where the second rail's share of a wheel's force crosses `threshold` (either way)."""
    above = np.asarray(share) >= threshold
    return np.nonzero(above[1:] != above[:-1])[0] + 1


def near_steps(n: int, steps: np.ndarray, half_width: int) -> np.ndarray:
    """Boolean (n,): within half_width steps of any of `steps`."""
    mark = np.zeros(n + 1)
    for s in steps:
        mark[max(s - half_width, 0)] += 1
        mark[min(s + half_width + 1, n)] -= 1
    return np.cumsum(mark)[:n] > 0


def p1_p2(t: np.ndarray, force: np.ndarray, transfers_s, settings: EvaluationSettings) -> tuple[float | None, float]:
    """(P1, P2) of one complete force record (same unit as force): P1 the raw maximum within the P1 window of
    any transfer time (s; None without one), P2 the maximum after the P2 low-pass."""
    fs = 1.0 / float(np.median(np.diff(t)))
    steps = np.searchsorted(t, np.asarray(transfers_s, float))
    near = near_steps(len(t), steps, round(settings.p1_window_ms * 1e-3 * fs))
    p1 = float(force[near].max()) if near.any() else None
    p2 = float(zero_phase(force, lowpass_sos(settings.p2.cutoff_Hz, settings.p2.order, fs)).max())
    return p1, p2


# ----------------------------------------------------------------------------------------------------------
# A run
# ----------------------------------------------------------------------------------------------------------
def _wheel_records(r: SimulationResult, wheel: int, settings: EvaluationSettings, fs: float) -> dict:
    """A wheel's complete records (N): raw, after the P2 low-pass and each force filter; the steps near a
    transfer."""
    F = r.wheel_force(wheel)
    out = {"raw": F, "P2": zero_phase(F, lowpass_sos(settings.p2.cutoff_Hz, settings.p2.order, fs))}
    for f in settings.force_filters:
        out[f.name] = zero_phase(F, lowpass_sos(f.cutoff_Hz, f.order, fs))
    second = r.P[:, SLOTS_PER_WHEEL * wheel + 1]
    share = np.where(F > 0, second / np.where(F > 0, F, 1.0), 0.0)
    steps = transfer_steps(share, settings.transfer_share)
    out["near_transfer"] = near_steps(len(F), steps, round(settings.p1_window_ms * 1e-3 * fs))
    return out


def _side_metrics(r: SimulationResult, records: dict, side_wheels, ranges: dict, settings, prefix: str) -> dict:
    """Per panel, maxima over the side's wheels, each wheel's samples attributed by its own x."""
    wx = r.wheel_x()
    names = ["raw", "P2"] + [f.name for f in settings.force_filters]
    out = {p: {} for p in ranges}
    for panel, (a, b) in ranges.items():
        best = {k: (-np.inf, np.nan) for k in names + ["P1"]}
        low = {"raw": np.inf, settings.unloading_filter: np.inf}
        for w in side_wheels:
            sel = (wx[:, w] >= a) & (wx[:, w] < b)
            if not sel.any():
                continue
            rec = records[w]
            for k in names:
                i = int(np.argmax(np.where(sel, rec[k], -np.inf)))
                if rec[k][i] > best[k][0]:
                    best[k] = (rec[k][i], wx[i, w])
            for k, value in low.items():
                low[k] = min(value, float(rec[k][sel].min() / r.P0[w]))
            near = sel & rec["near_transfer"]
            if near.any():
                i = int(np.argmax(np.where(near, rec["raw"], -np.inf)))
                if rec["raw"][i] > best["P1"][0]:
                    best["P1"] = (rec["raw"][i], wx[i, w])
        if not np.isfinite(best["raw"][0]):
            continue
        e = out[panel]
        e[prefix + "force_max_kN"] = best["raw"][0] / 1e3
        e[prefix + "P1_kN"], e[prefix + "P1_at_m"] = ((best["P1"][0] / 1e3, float(best["P1"][1]))
                                                      if np.isfinite(best["P1"][0]) else (None, None))
        e[prefix + "P2_kN"], e[prefix + "P2_at_m"] = best["P2"][0] / 1e3, float(best["P2"][1])
        for f in settings.force_filters:
            e[f"{prefix}{f.name}_max_kN"] = best[f.name][0] / 1e3
        e[prefix + "unloading_rate_max"] = 1.0 - low["raw"]
        e[f"{prefix}unloading_rate_{settings.unloading_filter}_max"] = 1.0 - low[settings.unloading_filter]
    return out


def _carbody_metrics(r: SimulationResult, ranges: dict, settings: EvaluationSettings, fs: float) -> dict:
    """Per panel (attributed by the leading wheelset's x): |car-body acceleration| maxima raw, band-limited,
    weighted, and the weighted r.m.s., at the car-body centre and above the front bogie (m/s^2)."""
    band = bandpass_sos(*settings.carbody_band_Hz, settings.carbody_band_order, fs)
    weight = weighting_sos(settings.comfort, fs)
    out = {p: {} for p in ranges}
    for prefix, acc in (("carbody_acc", r.qdd[:, 0]), ("carbody_front_acc", r.carbody_front_acc())):
        b, w = zero_phase(acc, band), weighted(acc, weight)
        for panel, (lo, hi) in ranges.items():
            sel = (r.x_lead >= lo) & (r.x_lead < hi)
            if not sel.any():
                continue
            out[panel].update({f"{prefix}_max_m_s2": float(np.abs(acc[sel]).max()),
                               f"{prefix}_band_max_m_s2": float(np.abs(b[sel]).max()),
                               f"{prefix}_weighted_max_m_s2": float(np.abs(w[sel]).max()),
                               f"{prefix}_weighted_rms_m_s2": float(np.sqrt(np.mean(w[sel] ** 2)))})
    return out


def metric_names(settings: EvaluationSettings) -> list[str]:
    """The numeric metrics evaluate() reports per panel under `settings` (for rank_by)."""
    side = ["force_max_kN", "P1_kN", "P2_kN"] + [f"{f.name}_max_kN" for f in settings.force_filters]
    side += ["unloading_rate_max", f"unloading_rate_{settings.unloading_filter}_max"]
    body = [f"{p}_{k}" for p in ("carbody_acc", "carbody_front_acc")
            for k in ("max_m_s2", "band_max_m_s2", "weighted_max_m_s2", "weighted_rms_m_s2")]
    return side + ["other_side_" + k for k in side] + body


def evaluate(r: SimulationResult, ranges: dict[str, tuple[float, float]],
             settings: EvaluationSettings | None = None) -> dict[str, dict]:
    """The evaluation of one run per panel (x ranges, m): for the switch-rail side (right) wheels and, as
    other_side_*, the left wheels: force_max_kN (raw), P1_kN / P1_at_m, P2_kN / P2_at_m, <filter>_max_kN,
    unloading_rate_max and unloading_rate_<filter>_max, each the maximum over the side's four wheels while
    the wheel is in the panel; car-body acceleration metrics (see _carbody_metrics); over_limit: the metrics
    above their limit."""
    settings = settings or load_evaluation()
    fs = 1.0 / float(np.median(np.diff(r.t)))
    records = {w: _wheel_records(r, w, settings, fs) for w in range(len(r.P0))}
    right = _side_metrics(r, records, range(1, len(r.P0), 2), ranges, settings, "")
    left = _side_metrics(r, records, range(0, len(r.P0), 2), ranges, settings, "other_side_")
    body = _carbody_metrics(r, ranges, settings, fs)
    out = {}
    for panel in ranges:
        e = {**right[panel], **left[panel], **body[panel]}
        if not e:
            continue
        e["over_limit"] = limits_exceeded(e, settings, float(r.P0.mean() / 1e3))
        out[panel] = e
    return out


def limits_exceeded(metrics: dict, settings: EvaluationSettings, static_kN: float) -> list[str]:
    """The metrics of one panel's evaluation above their limit in settings.limits (static_kN: the static
    wheel load, kN, for the limits given above it)."""
    return [lim.metric for lim in settings.limits
            if metrics.get(lim.metric) is not None and metrics[lim.metric] > lim.value_for(static_kN)]


# ----------------------------------------------------------------------------------------------------------
# Statistics over seeds and the ranking
# ----------------------------------------------------------------------------------------------------------
def seed_statistics(values) -> dict:
    """n, mean, standard deviation (n - 1), 95th percentile, min, max of the finite values (None if none)."""
    v = np.array([x for x in values if x is not None and np.isfinite(x)], float)
    if not len(v):
        return {"n": 0, "mean": None, "std": None, "p95": None, "min": None, "max": None}
    return {"n": len(v), "mean": float(v.mean()), "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
            "p95": float(np.percentile(v, 95)), "min": float(v.min()), "max": float(v.max())}


def paired_difference(a: dict, b: dict) -> dict:
    """The difference a - b of one metric over the seeds both have ({seed: value}): mean, its 95 % confidence
    half-width (paired Student t; the designs ran on the same irregularity per seed), significant (the
    interval excludes 0; None with fewer than 2 seeds) and exceeds_scatter (|mean| above both designs' own
    standard deviation over the seeds)."""
    seeds = [s for s in a if s in b and a[s] is not None and b[s] is not None]
    d = np.array([a[s] - b[s] for s in seeds], float)
    if not len(d):
        return {"n": 0, "mean": None, "ci95": None, "significant": None, "exceeds_scatter": None}
    mean = float(d.mean())
    if len(d) < 2:
        return {"n": 1, "mean": mean, "ci95": None, "significant": None, "exceeds_scatter": None}
    half = float(stats.t.ppf(0.975, len(d) - 1) * d.std(ddof=1) / math.sqrt(len(d)))
    scatter = max(np.std([a[s] for s in seeds], ddof=1), np.std([b[s] for s in seeds], ddof=1))
    return {"n": len(d), "mean": mean, "ci95": half, "significant": bool(abs(mean) > half),
            "exceeds_scatter": bool(abs(mean) > scatter)}


def _mean(values: dict) -> float:
    v = [x for x in values.values() if x is not None]
    return float(np.mean(v)) if v else math.inf


def rank_designs(values: dict[str, dict[int, dict]], criteria: tuple[str, ...]) -> dict:
    """Rank designs by the mean of criteria[0] (lower first); two neighbours change places when the first
    criterion whose paired difference is significant says the second is lower (so criteria[1] decides where
    criteria[0] does not, and so on; where none is significant the criteria[0] order stands).
    values[design][seed][metric]. Returns {"criteria", "order", "rows": [{rank, design, stats per criterion,
    vs_next: the paired differences to the next design per criterion and decided_by}]}."""
    by = {d: {c: {s: v.get(c) for s, v in seeds.items()} for c in criteria} for d, seeds in values.items()}

    def decisive(a: str, b: str) -> tuple[str | None, float]:
        """The first criterion whose difference b - a is significant, and that difference."""
        for c in criteria:
            d = paired_difference(by[b][c], by[a][c])
            if d["significant"]:
                return c, d["mean"]
        return None, 0.0

    final = sorted(values, key=lambda d: (_mean(by[d][criteria[0]]), d))
    for _ in range(len(final) ** 2):  # adjacent swaps until stable (bounded: the relation need not be transitive)
        swapped = False
        for i in range(len(final) - 1):
            if decisive(final[i], final[i + 1])[1] < 0:
                final[i], final[i + 1] = final[i + 1], final[i]
                swapped = True
        if not swapped:
            break
    rows = []
    for i, d in enumerate(final):
        row = {"rank": i + 1, "design": d, **{c: seed_statistics(by[d][c].values()) for c in criteria}}
        if i + 1 < len(final):
            nxt = final[i + 1]
            diffs = {c: paired_difference(by[nxt][c], by[d][c]) for c in criteria}
            decided = next((c for c in criteria if diffs[c]["significant"]), None)
            row["vs_next"] = {"design": nxt, **diffs, "decided_by": decided}
        rows.append(row)
    return {"criteria": list(criteria), "order": final, "rows": rows}
