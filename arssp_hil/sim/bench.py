"""The virtual bench, assembled in one place: the plant, its serial twins and (optionally) its CAN rig.

The plant stands on the turntable twin (its base motion is the table top's), the autocollimator twin
looks at the plant's boresight, and every plant step advances both twins by one control period
(`SteppedPlant`: the turntable before the plant's step, the autocollimator after it), so all of them
keep the bench's virtual time. With `can=True` the `CanRig` (three
virtual amplifiers, three sensor boards) drives the plant, one step per actuators SYNC.

Used by the in-process backends (`runtime/backend.py`: the bare model and the virtual bench) and by
`arssp-hil sim serve` (`serve.py`). When a CANopen master resets the amplifiers' communication (NMT
reset communication or reset node, as every bench start-up does), the rig calls `restart()`: a new
plant at rest, and the rig's SYNC count and sensor noise from the start — so each run a master
starts on a served bench sees the devices an in-process run builds afresh (several variants in one
command included).
Imports go one way: runtime → sim, never back.
"""

from __future__ import annotations

from arssp_hil.drivers.device_models import DeviceModels
from arssp_hil.model import Plant, PlantParams
from arssp_hil.units import arcsec_to_rad

from .serial_turntable import TurntableTwin


class TwinBase:
    """The turntable twin's table-top motion as a plant base motion (`sample(t) -> BaseState`).

    The twin advances over a period before the plant steps through it (`SteppedPlant`), so the plant
    samples the table top's continuous motion at its stage times: plant time t in the plant's step
    [k·dt, (k+1)·dt] (the plant's own expressions, k the twin's advances since this base was made,
    less one) is that fraction of the twin's last advance. `constant_within_step`: the table did
    not move over it, so one sample serves every stage time.
    """

    def __init__(self, twin: TurntableTwin, dt_s: float):
        self.twin = twin
        self._dt_s = dt_s
        self._origin = twin.advances
        self._step = (0, 0.0, 0.0, False)   # the step the twin's last advance covers: k + 1, start, end, moved

    def _last_step(self):
        steps = self.twin.advances - self._origin
        if steps != self._step[0]:
            self._step = (steps, (steps - 1) * self._dt_s, steps * self._dt_s, steps > 0 and self.twin.moved())
        return self._step

    @property
    def constant_within_step(self) -> bool:
        return not self._last_step()[3]

    def sample(self, t_s):
        _, t_start, t_end, moved = self._last_step()
        if not moved or t_s >= t_end:
            return self.twin.base_state()
        return self.twin.base_state_within(max(0.0, (t_s - t_start) / (t_end - t_start)))


def _forwarded(name: str) -> property:
    """The wrapped plant's attribute `name`, read through a property: the rig reads these every
    cycle, and a property is cheaper than the failed lookup that reaches `__getattr__`."""
    return property(lambda self: getattr(self._plant, name))


class SteppedPlant:
    """A plant whose every step also advances the serial twins by one control period: the turntable
    first (the plant stands on it: its motion over the period is known before the plant integrates
    through it), then the plant, then the rest (the autocollimator looks at the plant's end state)."""

    t_s, theta, theta_dot, current_A, prescribed, gyro_rates, gyro_mean_rates = map(
        _forwarded, ("t_s", "theta", "theta_dot", "current_A", "prescribed", "gyro_rates", "gyro_mean_rates"))

    def __init__(self, plant, turntable, others, dt_s):
        self._plant = plant
        self._turntable = turntable
        self._others = others
        self._dt_s = dt_s

    def step(self, u_V):
        self._turntable.advance(self._dt_s)
        self._plant.step(u_V)
        for twin in self._others:
            twin.advance(self._dt_s)

    def __getattr__(self, name):
        return getattr(self._plant, name)


class VirtualBench:
    """Every virtual device of profile `data` around one plant (a context manager).

    `plant` is the `Plant` (the simulated truth), `stepped` what the cycle I/O steps; `prescribed`
    (axis index → t_s -> (θ, θ', θ'')) makes axes follow a given motion; `rig` is the `CanRig`
    with `can=True`, else None, keeping `clock` time (`sync`: SYNC-counted, the bench's lockstep;
    `wall`: the monotonic clock, like hardware). `turntable` and `autocollimator` are the serial twins
    (ptys) of the instrument `models` (`drivers/device_models.py`; None: the profile's).
    """

    def __init__(self, data: dict, seed: int = 0, *, can: bool = True, prescribed=None, clock: str = "sync",
                 models: DeviceModels | None = None):
        self.data, self.seed = data, seed
        self._prescribed = prescribed
        dev = data["devices"]
        models = models or DeviceModels.from_profile(data)
        self.rig = None
        self.autocollimator = None
        self.turntable = models.turntable.make_twin(
            dev["turntable"], seed, arcsec_to_rad(data["sensors"].get("turntable_dither_arcsec", 0.0)))
        try:
            self.plant = self._plant()
            self.autocollimator = models.autocollimator.make_twin(
                dev["autocollimator"], lambda: self.plant.boresight_error_rad(), seed)
            self.stepped = self._stepped()
            if can:
                from .can_rig import CanRig

                self.rig = CanRig(data, self.stepped, seed=seed, clock=clock)
                self.rig.on_reset = self.restart
                self.rig.start()
        except BaseException:
            self.close()
            raise

    def _plant(self) -> Plant:
        params = PlantParams.from_profile(self.data)
        return Plant(params, TwinBase(self.turntable, params.dt_s), prescribed=self._prescribed)

    def _stepped(self) -> SteppedPlant:
        return SteppedPlant(self.plant, self.turntable, [self.autocollimator], self.data["sample_time_s"])

    def restart(self) -> SteppedPlant:
        """A new plant at rest (the rig calls this on NMT reset communication); the one to step."""
        self.plant = self._plant()
        self.stepped = self._stepped()
        return self.stepped

    @property
    def fault_targets(self) -> dict:
        """What fault injection acts on: `can` and `boards` (the rig), `turntable`, `autocollimator`."""
        return {"can": self.rig, "boards": self.rig, "turntable": self.turntable,
                "autocollimator": self.autocollimator}

    def describe(self) -> dict:
        """The devices' addresses: CAN channels, node and board IDs, pty paths."""
        dev = self.data["devices"]
        return {
            "can": {role: f"{c['interface']}:{c['channel']}" + "".join(
                f" {k}={v}" for k, v in sorted(c.get("bus_kwargs", {}).items()))
                for role, c in dev["can"].items()},
            "amplifier_node_ids": dict(dev["amplifiers"]["node_ids"]),
            "sensor_board_ids": dict(dev["sensor_boards"]["board_ids"]),
            "turntable": self.turntable.slave_path,
            "autocollimator": self.autocollimator.slave_path,
        }

    def close(self) -> None:
        """Stop the rig (joins its receive threads) and close the ptys. Idempotent."""
        if self.rig is not None:
            self.rig.stop()
        for twin in (self.turntable, self.autocollimator):
            if twin is not None:
                twin.close()

    def __enter__(self) -> "VirtualBench":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
