"""What each registered protocol measures, by protocol name: the measurement catalog as the
protocols declare it (`Protocol.measurements`, `band_limits`, `higher_is_better`, `axes`)."""

from __future__ import annotations

from arssp_hil.protocols.plugin import AXES_MEASURED
from arssp_hil.protocols.registry import protocol


def axes(name: str) -> tuple:
    """The axes protocol `name`'s per-axis measurements can name."""
    return protocol(name).axes


def declared(name: str, measurement: str) -> bool:
    """Whether protocol `name` declares a measurement called `measurement`."""
    return protocol(name).declares(measurement)


def band_declared(name: str, quantity: str) -> bool:
    """Whether `quantity` is one protocol `name` takes limits on per frequency band."""
    return protocol(name).declares_band_limit(quantity)


def higher_is_better(name: str, measurement: str) -> bool:
    """Whether a larger value of `measurement` is better (an attenuation)."""
    return protocol(name).is_higher_better(measurement)


def names(name: str) -> str:
    """The declared patterns, for a message."""
    return protocol(name).measurement_names()


def first_measurement(name: str) -> str:
    """The first declared measurement, on pitch where it measures pitch (a campaign's default metric)."""
    plugin = protocol(name)
    axis = AXES_MEASURED[0] if AXES_MEASURED[0] in plugin.axes else plugin.axes[0]
    return plugin.measurements[0][0].replace("{axis}", axis)
