"""Unit conversions. Every dB/linear/dBm/W conversion in the package goes through here."""

from __future__ import annotations

from typing import overload

import numpy as np

from gcqap_mission._typing import FloatArray

SPEED_OF_LIGHT_M_S = 299_792_458.0
BOLTZMANN_J_K = 1.380649e-23
# kT at the reference temperature 290 K, in dBm per Hz (-173.98): thermal noise density
THERMAL_NOISE_DBM_HZ = 10.0 * np.log10(BOLTZMANN_J_K * 290.0 * 1e3).item()


@overload
def db_to_lin(x_db: float) -> float: ...
@overload
def db_to_lin(x_db: FloatArray) -> FloatArray: ...
def db_to_lin(x_db: float | FloatArray) -> float | FloatArray:
    """Power ratio in dB to linear: ``10^(x/10)``."""
    return np.power(10.0, np.divide(x_db, 10.0))


@overload
def lin_to_db(x_lin: float) -> float: ...
@overload
def lin_to_db(x_lin: FloatArray) -> FloatArray: ...
def lin_to_db(x_lin: float | FloatArray) -> float | FloatArray:
    """Linear power ratio to dB: ``10 log10(x)``."""
    return np.multiply(10.0, np.log10(x_lin))


@overload
def dbm_to_w(x_dbm: float) -> float: ...
@overload
def dbm_to_w(x_dbm: FloatArray) -> FloatArray: ...
def dbm_to_w(x_dbm: float | FloatArray) -> float | FloatArray:
    """Power in dBm to watts: ``10^((x - 30)/10)``."""
    return np.power(10.0, np.divide(np.subtract(x_dbm, 30.0), 10.0))


@overload
def w_to_dbm(x_w: float) -> float: ...
@overload
def w_to_dbm(x_w: FloatArray) -> FloatArray: ...
def w_to_dbm(x_w: float | FloatArray) -> float | FloatArray:
    """Power in watts to dBm."""
    return np.add(np.multiply(10.0, np.log10(x_w)), 30.0)


def rad_to_deg(x_rad: FloatArray) -> FloatArray:
    """Radians to degrees."""
    return np.degrees(x_rad)


def deg_to_rad(x_deg: FloatArray) -> FloatArray:
    """Degrees to radians."""
    return np.radians(x_deg)


__all__ = [
    "BOLTZMANN_J_K",
    "SPEED_OF_LIGHT_M_S",
    "THERMAL_NOISE_DBM_HZ",
    "db_to_lin",
    "dbm_to_w",
    "deg_to_rad",
    "lin_to_db",
    "rad_to_deg",
    "w_to_dbm",
]
