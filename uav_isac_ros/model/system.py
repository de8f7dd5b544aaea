"""The SI system model of Section II, built once from a scenario.

The model holds the derived constants and the exact formulas every other module checks against:

* ``g0_m2 = beta*P/sigma^2``: the communication SNR is ``g0/d^2`` (Section II-A).
* ``radar_m4 = sigma_r*G_r*beta*P/sigma_0^2``: the echo SNR is ``radar/d^4``
  (``eq:snr_detect``).
* ``eta_m2 = radar/alpha_t``: the range-noise variance is ``d^4/eta``
  (ERRATA 4: eta has units of m^2).
* ``detection_radius_m``: the horizontal detection radius d0_bar of Section
  III-A, given directly or from the SNR threshold xi_d.

The dB conversions are in ``units.py``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

from uav_isac_ros.model.commanded import Interpolation
from uav_isac_ros.model.units import db_to_linear, dbm_to_watt, max_detection_distance_m, radar_constant_m4

if TYPE_CHECKING:  # the model needs only a scenario's attributes; no import cycle with scenario.py
    from uav_isac_ros.scenario import Scenario

__all__ = ["Model", "db_to_linear", "dbm_to_watt", "max_detection_distance_m", "radar_constant_m4"]


def _optional_float(value: Any) -> Optional[float]:
    return None if value is None else float(value)


@dataclass(frozen=True)
class Model:
    """Constants of one scenario in SI units (metres, seconds, watts)."""

    altitude_m: float
    period_s: float
    num_slots: int
    slot_s: float
    max_speed_mps: float
    localization_slots: int
    g0_m2: float
    radar_m4: float
    eta_m2: float
    crb_max_m2: float
    detection_radius_m: float
    detection_snr_threshold: float
    tracking_tolerance_m: float = 0.0  # eps: the vehicle is within eps of pose n in slot n (CONTRACT section 5)
    # A: the commanded trajectory is the periodic cubic spline with |p'| <= V and |p''| <= A at every time
    # (CONTRACT section 6, ``model/commanded.py``); None: linear between poses (the seed's model)
    max_acceleration_mps2: Optional[float] = None

    @classmethod
    def from_scenario(cls, sc: Scenario) -> "Model":
        radar = radar_constant_m4(sc)
        h = sc.altitude_m
        if sc.detection_radius_m is not None:
            d0_bar = sc.detection_radius_m
            xi_d = radar / (d0_bar**2 + h**2) ** 2
        else:
            xi_d = db_to_linear(sc.detection_snr_db)
            d0_bar = math.sqrt(max_detection_distance_m(sc) ** 2 - h**2)
        return cls(
            altitude_m=h,
            period_s=sc.period_s,
            num_slots=sc.num_slots,
            slot_s=sc.period_s / sc.num_slots,
            max_speed_mps=sc.max_speed_mps,
            localization_slots=sc.localization_slots,
            g0_m2=db_to_linear(sc.channel_gain_db) * dbm_to_watt(sc.transmit_power_dbm) / dbm_to_watt(sc.comm_noise_dbm),
            radar_m4=radar,
            eta_m2=radar / sc.range_noise_scale,
            crb_max_m2=sc.crb_max_m2,
            detection_radius_m=d0_bar,
            detection_snr_threshold=xi_d,
            tracking_tolerance_m=float(getattr(sc, "tracking_tolerance_m", 0.0)),
            max_acceleration_mps2=_optional_float(getattr(sc, "max_acceleration_mps2", None)),
        )

    @property
    def spline(self) -> bool:
        """The commanded trajectory is the periodic cubic spline (``max_acceleration_mps2`` given)."""
        return self.max_acceleration_mps2 is not None

    @property
    def interpolation(self) -> Interpolation:
        return Interpolation.CUBIC_SPLINE if self.spline else Interpolation.LINEAR

    @property
    def guaranteed_detection_radius_m(self) -> float:
        """d0_bar - eps: the horizontal radius within which every position of a slot's tolerance disc detects
        (Omega of Lemma 1 shrunk by the tracking tolerance); d0_bar itself when eps = 0."""
        return self.detection_radius_m - self.tracking_tolerance_m

    @property
    def max_step_m(self) -> float:
        """delta*V: the largest distance between consecutive slot positions."""
        return self.slot_s * self.max_speed_mps

    def squared_distance_m2(self, xy_m: np.ndarray, points_m: np.ndarray) -> np.ndarray:
        """d_n(p)^2 = |q_n - p|^2 + H^2 (``eq:dist_def``), shape (N, P)."""
        diff = np.asarray(xy_m, float)[:, None, :] - np.asarray(points_m, float)[None, :, :]
        return np.einsum("npi,npi->np", diff, diff) + self.altitude_m**2

    def rates_bits_per_s_hz(self, xy_m: np.ndarray, users_m: np.ndarray) -> np.ndarray:
        """R_{n,k} = log2(1 + g0/d_n(w_k)^2), shape (N, K)."""
        return np.log2(1.0 + self.g0_m2 / self.squared_distance_m2(xy_m, users_m))

    def throughput_bits_per_hz(self, xy_m: np.ndarray, schedule: np.ndarray, users_m: np.ndarray) -> np.ndarray:
        """U_k = sum_n a_{n,k} * delta * R_{n,k} over one period, shape (K,)."""
        return self.slot_s * np.einsum("nk,nk->k", np.asarray(schedule, float), self.rates_bits_per_s_hz(xy_m, users_m))

    def echo_snr(self, xy_m: np.ndarray, points_m: np.ndarray) -> np.ndarray:
        """gamma_s(q_n) = radar/d_n(s)^4 (``eq:snr_detect``), linear, shape (N, P)."""
        return self.radar_m4 / self.squared_distance_m2(xy_m, points_m) ** 2

    def echo_snr_paired(self, xy_m: np.ndarray, points_m: np.ndarray) -> np.ndarray:
        """Echo SNR of paired rows: ``out[i]`` for UAV position ``xy_m[i]`` and point ``points_m[i]``, (P,)."""
        d = np.asarray(xy_m, float).reshape(-1, 2) - np.asarray(points_m, float).reshape(-1, 2)
        return self.radar_m4 / ((d * d).sum(-1) + self.altitude_m**2) ** 2

    def echo_snr_at_horizontal_distance(self, horizontal_m: np.ndarray) -> np.ndarray:
        """gamma = radar/d^4 with d^2 = horizontal^2 + H^2 (``eq:snr_detect``), linear."""
        return self.radar_m4 / (np.asarray(horizontal_m, float) ** 2 + self.altitude_m**2) ** 2

    def step_lengths_m(self, xy_m: np.ndarray) -> np.ndarray:
        """|q_{n+1} - q_n| for n = 1..N, closing the loop (q_{N+1} = q_1)."""
        xy = np.asarray(xy_m, float)
        return np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1)
