"""Device models: the driver, command table and twin a turntable or autocollimator model is made of.

A model is one entry point, in group `arssp_hil.turntables` or `arssp_hil.autocollimators`
(`arssp_hil/plugins.py`), naming a `TurntableModel` or `AutocollimatorModel`; the profile chooses it
by name (`devices.turntable.model`, default `DEFAULT_TURNTABLE`; `devices.autocollimator.model`,
default `DEFAULT_AUTOCOLLIMATOR`). `DeviceModels.from_profile` looks both up once per backend (a
variant's session); the backend hands them to the virtual bench (the twins) and to the instruments
(the drivers).

A turntable with the built-in grammar needs no model of its own: its command table, one YAML file
named by `devices.turntable.commands`, is spoken by the built-in driver and twin alike. A new wire
protocol is a driver (implementing `Turntable` or `Autocollimator`) and a twin, registered as one model.

A twin is built on a pty and offers what the bench calls on it: `arssp_hil/sim/twins.py`'s
`TurntableTwinBase` or `AutocollimatorTwinBase`; fault injection needs the built-in twins' fault
hooks (`runtime/faults.py`), and refuses a fault whose hook the model's twin lacks.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from arssp_hil import plugins
from arssp_hil.errors import UsageError

from .autocollimator import Autocollimator
from .serial_tables import TurntableTable, turntable_table
from .turntable import Turntable

DEFAULT_TURNTABLE = "acutrol"
DEFAULT_AUTOCOLLIMATOR = "normat5000"


@dataclass(frozen=True)
class TurntableModel:
    """`driver` (a `Turntable`), `twin` (called as `twin(table=, seed=, baudrate=, dither_rad=)`)
    and `commands`, the model's command table file (None: drivers/turntable_commands.yaml)."""

    driver: type[Turntable]
    twin: Callable
    commands: str | None = None

    def table(self, config: Mapping) -> TurntableTable:
        """The command table of profile section `config`: its `commands` file, else the model's."""
        return turntable_table(config if config.get("commands") or not self.commands
                               else {"commands": self.commands})

    def open(self, config: Mapping, port: str) -> Turntable:
        """The model's driver on `port`."""
        return self.driver.from_config(config, port=port, table=self.table(config))

    def make_twin(self, config: Mapping, seed: int, dither_rad: float):
        """The model's twin for profile section `config`."""
        return self.twin(table=self.table(config), seed=seed, baudrate=config["baudrate"], dither_rad=dither_rad)


@dataclass(frozen=True)
class AutocollimatorModel:
    """`driver` (an `Autocollimator`) and `twin` (called as `twin(residual_rad, seed=, baudrate=,
    line_format=)`, `residual_rad() -> (x, y)` the boresight's residual it looks at)."""

    driver: type[Autocollimator]
    twin: Callable

    def open(self, config: Mapping, port: str) -> Autocollimator:
        """The model's driver on `port`."""
        return self.driver.from_config(config, port=port)

    def make_twin(self, config: Mapping, residual_rad: Callable, seed: int):
        """The model's twin for profile section `config`."""
        return self.twin(residual_rad, seed=seed, baudrate=config["baudrate"], line_format=config["line_format"])


@dataclass(frozen=True)
class DeviceModels:
    """A run's turntable and autocollimator models."""

    turntable: TurntableModel
    autocollimator: AutocollimatorModel

    @classmethod
    def from_profile(cls, data: Mapping) -> "DeviceModels":
        dev = data["devices"]
        return cls(turntable_model(dev["turntable"]), autocollimator_model(dev["autocollimator"]))


def turntable_model(config: Mapping) -> TurntableModel:
    """The model profile section `devices.turntable` names (UsageError for one not registered)."""
    return _lookup(plugins.TURNTABLES, "devices.turntable.model", config.get("model", DEFAULT_TURNTABLE),
                   TurntableModel)


def autocollimator_model(config: Mapping) -> AutocollimatorModel:
    """The model profile section `devices.autocollimator` names (UsageError for one not registered)."""
    return _lookup(plugins.AUTOCOLLIMATORS, "devices.autocollimator.model",
                   config.get("model", DEFAULT_AUTOCOLLIMATOR), AutocollimatorModel)


def _lookup(group: str, key: str, name: str, kind: type):
    models = plugins.registered(group)
    model = models.get(name)
    if model is None:
        raise UsageError(f"{key}: unknown model {name!r} (registered in entry point group {group}: "
                         f"{', '.join(models) or 'none'})")
    if not isinstance(model, kind):
        raise UsageError(f"{key}: {name!r} is registered as an object of type {type(model).__name__}, "
                         f"not a {kind.__name__}")
    return model
