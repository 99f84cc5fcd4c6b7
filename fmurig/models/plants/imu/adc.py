"""The annex's analog IMU read through an ADC (annex A of the quadrotor thesis).

An accelerometer axis outputs v = v_zero_g + sens·f/g [V] (f the specific force), a gyro
axis v = v_zero_rate + sens·ω [V] with ω in deg/s. The ADC of `bits` bits and reference
v_ref gives counts = round(v·(2^bits − 1)/v_ref), clamped to [0, 2^bits − 1]. The
program reads them back with

    R = (counts·v_ref/(2^bits − 1) − v_zero_g)/sens        [g]       (QA.11–A.13)
    Rate = (counts·v_ref/(2^bits − 1) − v_zero_rate)/sens  [deg/s]   (QA.25–A.26)

(the annex writes 1023 for its 10-bit ADC).
"""
import math

STANDARD_GRAVITY = 9.80665


def counts(volts, bits, v_ref):
    full = (1 << bits) - 1
    return max(0, min(full, round(volts * full / v_ref)))


def volts_of(count, bits, v_ref):
    return count * v_ref / ((1 << bits) - 1)


def accelerometer_counts(specific_force, v_zero_g, sensitivity, bits, v_ref):
    """ADC counts of one accelerometer axis for a specific force [m/s²]."""
    return counts(v_zero_g + sensitivity * specific_force / STANDARD_GRAVITY, bits, v_ref)


def accelerometer_reading(count, v_zero_g, sensitivity, bits, v_ref):
    """QA.11–A.13 in g."""
    return (volts_of(count, bits, v_ref) - v_zero_g) / sensitivity


def gyro_counts(rate, v_zero_rate, sensitivity, bits, v_ref):
    """ADC counts of one gyro axis for an angular rate [rad/s]; sensitivity in V/(deg/s)."""
    return counts(v_zero_rate + sensitivity * math.degrees(rate), bits, v_ref)


def gyro_reading(count, v_zero_rate, sensitivity, bits, v_ref):
    """QA.25–A.26 in deg/s."""
    return (volts_of(count, bits, v_ref) - v_zero_rate) / sensitivity
