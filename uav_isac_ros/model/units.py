"""dB and dBm conversions and the radio constants of a scenario's dB keys.

Both ``scenario.py`` (validating that the detection threshold is reachable) and
``model.py`` (the SI model) need them; they live here so that neither imports the other
for them. ``sc`` is anything with the scenario's dB attributes (a ``Scenario``).
"""
from __future__ import annotations


def db_to_linear(db: float) -> float:
    return 10.0 ** (db / 10.0)


def dbm_to_watt(dbm: float) -> float:
    return 10.0 ** (dbm / 10.0) / 1000.0


def radar_constant_m4(sc) -> float:
    """sigma_r*G_r*beta*P/sigma_0^2: echo SNR times d^4 (``eq:snr_detect``)."""
    return (db_to_linear(sc.rcs_gain_db) * db_to_linear(sc.channel_gain_db) * dbm_to_watt(sc.transmit_power_dbm)
            / dbm_to_watt(sc.sensing_noise_dbm))


def max_detection_distance_m(sc) -> float:
    """The largest slant distance at which the echo SNR reaches xi_d (Section III-A)."""
    return (radar_constant_m4(sc) / db_to_linear(sc.detection_snr_db)) ** 0.25
