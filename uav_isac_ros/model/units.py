"""dB and dBm conversions and the radio constants of a scenario's dB keys.

Both ``scenario.py`` (validating that the detection threshold is reachable) and
``model/system.py`` (the SI model) need them; they take explicit values, so the model knows no input
schema.
"""
from __future__ import annotations


def db_to_linear(db: float) -> float:
    return 10.0 ** (db / 10.0)


def dbm_to_watt(dbm: float) -> float:
    return 10.0 ** (dbm / 10.0) / 1000.0


def radar_constant_m4(rcs_gain_db: float, channel_gain_db: float, transmit_power_dbm: float,
                      sensing_noise_dbm: float) -> float:
    """sigma_r*G_r*beta*P/sigma_0^2: echo SNR times d^4 (``eq:snr_detect``)."""
    return (db_to_linear(rcs_gain_db) * db_to_linear(channel_gain_db) * dbm_to_watt(transmit_power_dbm)
            / dbm_to_watt(sensing_noise_dbm))


def max_detection_distance_m(radar_m4: float, detection_snr_db: float) -> float:
    """The largest slant distance at which the echo SNR radar/d^4 reaches xi_d (Section III-A)."""
    return (radar_m4 / db_to_linear(detection_snr_db)) ** 0.25
