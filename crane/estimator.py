"""Rate estimation from sampled positions, for plants that measure positions only."""
import math


def filtered_difference(value, previous_value, previous_rate, h, f_c):
    """One update of a first-order low-pass filtered backward difference.

    raw = (value - previous_value) / h
    rate = previous_rate + beta (raw - previous_rate),  beta = 1 - exp(-2 pi f_c h)

    This is the exact discretisation (zero-order hold) of a first-order filter with cutoff
    f_c applied to the backward difference: a quantised encoder signal is differentiated and
    its noise is attenuated above f_c, at the price of a lag of about 1 / (2 pi f_c).

    Parameters
    ----------
    value, previous_value : float
        The sample now and one sample period earlier (any unit, e.g. m or rad).
    previous_rate : float
        The previous estimate (unit per second).
    h : float
        Sample period [s], > 0.
    f_c : float
        Cutoff frequency [Hz], > 0.

    Returns
    -------
    float
        The rate estimate (unit per second).
    """
    beta = 1.0 - math.exp(-2.0 * math.pi * f_c * h)
    return previous_rate + beta * ((value - previous_value) / h - previous_rate)
