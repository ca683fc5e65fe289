"""What a gyro board's rate is (profile `sensors.gyro_output`, drivers/README.md "Sensor board"): the
mean over the period since the last SYNC (an integrating board: the plant's `gyro_mean_rates`) or the
rate at the SYNC (`gyro_rates`). The twins' boards measure by it; the estimator and the encoder check
integrate by it."""

GYRO_OUTPUTS = ("mean", "sample")


def gyro_output(sensors: dict) -> str:
    """The profile `sensors` section's `gyro_output`; `mean` when not given."""
    return sensors.get("gyro_output", "mean")


def mean_rates(gyro_output: str, owner: str) -> bool:
    """Whether the boards' rates are period means (else samples at the SYNC); anything else is
    refused, naming `owner`."""
    if gyro_output not in GYRO_OUTPUTS:
        raise ValueError(f"{owner} gyro_output {gyro_output!r}: expected one of {GYRO_OUTPUTS}")
    return gyro_output == "mean"
