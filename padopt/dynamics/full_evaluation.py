"""The evaluation of a run of the full model (issue 16 with the evaluation of issue 11): the vertical
quantities by padopt.dynamics.evaluation.evaluate itself, on a vertical view of the full result (the wheel
forces Q per contact slot, the car's 17 vertical DOFs, the wheels' positions), plus the lateral quantities
per panel: lateral wheel-rail force |Y| and derailment coefficient Y/Q per side (each wheel's samples in the
panel the wheel is in, as evaluate does for Q; raw and, with Y and Q after each force filter of the
evaluation file, filtered: the raw Y/Q peaks are spikes of 2-3 steps where the contact changes rail or
table), wheelset lateral displacement relative to the rails (each
wheelset by its own x) and car-body lateral acceleration raw and band-limited (by the leading wheelset's x,
the band of the evaluation file, as the vertical car-body acceleration).

Not available from the full model (skipped, named in NOT_AVAILABLE): the vertical rail displacement under
the wheels (the full model does not record it) and the wheel's own vertical displacement; nothing of
evaluate() needs them. Units: SI inside; kN, mm and m/s^2 in the metrics (named in the keys).
"""
from __future__ import annotations

import numpy as np

from padopt.dynamics.evaluation import (
    EvaluationSettings,
    bandpass_sos,
    evaluate,
    limits_exceeded,
    load_evaluation,
    lowpass_sos,
    zero_phase,
)
from padopt.dynamics.evaluation import metric_names as vertical_metric_names
from padopt.dynamics.full_contact import OUT_Q
from padopt.dynamics.full_model import FullResult, wheel_outputs
from padopt.dynamics.results import SimulationResult
from padopt.dynamics.vehicle import Vehicle
from padopt.dynamics.vehicle_full import FULL_DOF_NAMES

SIDE_METRICS = ("lateral_force_max_kN", "derailment_coefficient_max")
BODY_METRICS = ("wheelset_lateral_max_mm", "carbody_lateral_acc_max_m_s2", "carbody_lateral_acc_band_max_m_s2")
LATERAL_METRICS = SIDE_METRICS + tuple("other_side_" + k for k in SIDE_METRICS) + BODY_METRICS
NOT_AVAILABLE = {"rail_displacement_max_mm": "the full model does not record the vertical rail displacement "
                                            "under the wheels (FullResult has the lateral one only)",
                 "comfort weighting of the lateral acceleration (Wd)": "the evaluation file has the vertical "
                                                                       "weighting Wb only"}
DIRECTIONS = {"facing": 1.0, "trailing": -1.0}


def vertical_view(r: FullResult, vehicle: Vehicle, direction: str = "facing") -> SimulationResult:
    """The full run as a SimulationResult of the vertical model's form, for evaluation.evaluate: t (s),
    x_lead (m), q and qdd on the vertical car's 17 DOFs (same names and signs in both cars), the vertical
    force Q per slot P (n, 16) (N, main and second rail per wheel, the vertical model's slot order), the
    static wheel load W/8 per wheel (N), the wheel positions and bogie centre of `vehicle` (the car whose
    schedule the full model runs on, m) and the direction of travel. z_rail and z_wheel are NaN: not
    recorded by the full model."""
    idx = [FULL_DOF_NAMES.index(name) for name in vehicle.dof_names]
    n = len(r.t)
    nan = np.full((n, r.slots.shape[1]), np.nan)
    return SimulationResult(r.t, r.x_lead, r.q[:, idx], r.qdd[:, idx], r.slots[:, :, OUT_Q], nan,
                            np.full((n, 8), np.nan), np.full(8, r.static_wheel_load_N), vehicle.wheel_offsets_m(),
                            vehicle.parameters.half_bogie_centre_distance_m, direction=DIRECTIONS[direction])


def _side_lateral(Y: np.ndarray, yq: np.ndarray, wx: np.ndarray, wheels, a: float, b: float) -> dict:
    """Max |Y| (kN), max Y/Q (-, where Q > 0) and where Y/Q peaks (m) over `wheels`, each while in [a, b);
    Y, yq (n, 8)."""
    y_max, yq_max, at = -np.inf, -np.inf, np.nan
    for w in wheels:
        sel = (wx[:, w] >= a) & (wx[:, w] < b)
        if not sel.any():
            continue
        y_max = max(y_max, float(np.abs(Y[sel, w]).max()))
        ratio = np.where(sel & np.isfinite(yq[:, w]), yq[:, w], -np.inf)
        i = int(np.argmax(ratio))
        if ratio[i] > yq_max:
            yq_max, at = float(ratio[i]), float(wx[i, w])
    if not np.isfinite(y_max):
        return {}
    return {"lateral_force_max_kN": y_max / 1e3,
            "derailment_coefficient_max": yq_max if np.isfinite(yq_max) else None,
            "derailment_coefficient_at_m": at if np.isfinite(yq_max) else None}


def filtered_lateral(w: dict, settings: EvaluationSettings, fs: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per force filter of the evaluation file (name: (Y, Y/Q), each (n, 8)): Y and Q of every wheel after
    the filter (zero phase over the whole record, fs in Hz), their ratio where the filtered Q > 0."""
    out = {}
    for f in settings.force_filters:
        sos = lowpass_sos(f.cutoff_Hz, f.order, fs)
        Y, Q = zero_phase(w["Y_N"], sos), zero_phase(w["Q_N"], sos)
        out[f.name] = (Y, np.where(Q > 0.0, Y / np.where(Q > 0.0, Q, 1.0), np.nan))
    return out


def _sides(Y: np.ndarray, yq: np.ndarray, wx: np.ndarray, a: float, b: float, tag: str = "") -> dict:
    """_side_lateral for the right wheels and, as other_side_*, the left ones; keys with _<tag> after the
    quantity's name (a filter's)."""
    out = {}
    for prefix, wheels in (("", range(1, 8, 2)), ("other_side_", range(0, 8, 2))):
        for k, v in _side_lateral(Y, yq, wx, wheels, a, b).items():
            name = k if not tag else k.replace("_max", f"_{tag}_max").replace("_at_m", f"_{tag}_at_m")
            out[prefix + name] = v
    return out


def lateral_metrics(r: FullResult, view: SimulationResult, ranges: dict, settings: EvaluationSettings) -> dict:
    """Per panel (x ranges, m) the full model's lateral quantities: for the right (switch-rail side) wheels
    and, as other_side_*, the left ones, the maximum |Y| (kN) and Y/Q (Q > 0; and where it peaks, m), each
    wheel in the panel it is in, raw and after each force filter of the evaluation file (Y and Q filtered,
    then their ratio: lateral_force_<filter>_max_kN, derailment_coefficient_<filter>_max); the maximum |wheelset lateral displacement relative to the rails| (mm, each
    wheelset by its own x); the car-body lateral acceleration's maximum |.| raw and after the evaluation's
    car-body band-pass (zero phase over the whole record; m/s^2), by the leading wheelset's x."""
    w = wheel_outputs(r)
    wx = view.wheel_x()
    fs = 1.0 / float(np.median(np.diff(r.t)))
    acc = r.qdd[:, FULL_DOF_NAMES.index("carbody_lateral")]
    band = zero_phase(acc, bandpass_sos(*settings.carbody_band_Hz, settings.carbody_band_order, fs))
    lat = np.abs(w["wheelset_lateral_m"])
    filtered = filtered_lateral(w, settings, fs)
    out = {}
    for panel, (a, b) in ranges.items():
        e = _sides(w["Y_N"], w["Y_over_Q"], wx, a, b)
        for name, (Y, yq) in filtered.items():
            e.update(_sides(Y, yq, wx, a, b, name))
        ws = [lat[(wx[:, 2 * i] >= a) & (wx[:, 2 * i] < b), i] for i in range(lat.shape[1])]
        ws = [v for v in ws if len(v)]
        if ws:
            e["wheelset_lateral_max_mm"] = float(max(v.max() for v in ws) * 1e3)
        sel = (r.x_lead >= a) & (r.x_lead < b)
        if sel.any():
            e["carbody_lateral_acc_max_m_s2"] = float(np.abs(acc[sel]).max())
            e["carbody_lateral_acc_band_max_m_s2"] = float(np.abs(band[sel]).max())
        if e:
            out[panel] = e
    return out


def evaluate_full(r: FullResult, ranges: dict[str, tuple[float, float]], vehicle: Vehicle,
                  direction: str = "facing", settings: EvaluationSettings | None = None) -> dict[str, dict]:
    """The evaluation of one full-model run per panel: evaluation.evaluate on vertical_view (P1/P2, filtered
    forces, unloading rates, car-body vertical metrics; the same keys as the vertical confirmation) merged
    with lateral_metrics; over_limit over both (the evaluation file's limits)."""
    settings = settings or load_evaluation()
    view = vertical_view(r, vehicle, direction)
    vertical = evaluate(view, ranges, settings)
    lateral = lateral_metrics(r, view, ranges, settings)
    out = {}
    for panel in ranges:
        e = {**vertical.get(panel, {}), **lateral.get(panel, {})}
        if e:
            e["over_limit"] = limits_exceeded(e, settings, float(view.P0.mean() / 1e3))
            out[panel] = e
    return out


def lateral_metric_names(settings: EvaluationSettings) -> list[str]:
    """The lateral metrics evaluate_full reports per panel under `settings` (LATERAL_METRICS and, per force
    filter, lateral_force_<filter>_max_kN and derailment_coefficient_<filter>_max of both sides)."""
    side = [f"{k}_{f.name}_max" + ("_kN" if k == "lateral_force" else "")
            for f in settings.force_filters for k in ("lateral_force", "derailment_coefficient")]
    return list(LATERAL_METRICS[:-len(BODY_METRICS)]) + side + ["other_side_" + k for k in side] + list(BODY_METRICS)


def metric_names(settings: EvaluationSettings) -> list[str]:
    """The numeric metrics evaluate_full reports per panel (for rank_by): the vertical model's and the
    lateral ones."""
    return vertical_metric_names(settings) + lateral_metric_names(settings)
