"""Rate gyro reading: rate_meas = rate + bias + noise (P3.55–3.58), then an optional
quantization to the nearest multiple of `resolution` (0 = none)."""


def quantize(value, resolution):
    return round(value / resolution) * resolution if resolution > 0.0 else value
