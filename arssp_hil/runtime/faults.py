"""Fault injection into the virtual bench, and the bench's defined reaction to each fault.

A fault is scheduled from the profile (`faults: [{name: board-mute, at_s: 0.8, axis: pitch}]`) or
the CLI (`--fault board-mute:at_s=0.8,axis=pitch`), and applied to the twins between two control
cycles once the bench's time reaches `at_s`. Every fault has one documented reaction (`FAULTS`):

- `safe-stop`: the supervisor (or a typed device error) stops the run — the drives disabled,
  turntable stopped with its interlock open, every recorded cycle on disk, exit 3;
- `ride-through`: the bench keeps running and counts the event in the record;
- `degrade`: the bench keeps running, leaves the affected data out (e.g. invalid autocollimator
  readings are never averaged) and writes a warning into the record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from arssp_hil import AXES
from arssp_hil.errors import UsageError


@dataclass(frozen=True)
class FaultSpec:
    """What a fault does, its parameters (name → default) and the bench's reaction."""

    description: str
    reaction: str
    params: dict = field(default_factory=dict)
    needs: str = "can"  # can | boards (a board's measurement, bare too) | turntable | autocollimator |
    # serial (the `device` parameter says which)


FAULTS = {
    "amplifier-fault": FaultSpec(
        "an amplifier faults (EMCY with the CiA 402 error code, drive to FAULT)", "safe-stop",
        {"axis": "pitch", "kind": "overcurrent"}),
    "amplifier-sto": FaultSpec(
        "an amplifier's power stage is switched off without an EMCY (safe torque off, enable input "
        "lost): the drive drops to SWITCH ON DISABLED", "safe-stop", {"axis": "pitch"}),
    "amplifier-mute": FaultSpec("an amplifier stops answering (powered off, cable cut)", "safe-stop",
                                {"axis": "pitch"}),
    "board-mute": FaultSpec("a gyro/encoder board stops sending frames", "safe-stop", {"axis": "pitch"}),
    "counter-jump": FaultSpec("a board's rolling counter skips a value", "ride-through", {"axis": "pitch"}),
    "can-frame-loss": FaultSpec(
        "the devices' cyclic frames on a channel are lost: a loss starts with probability `rate` per "
        "frame and takes `burst` frames (seeded from the run seed); held and counted, safe-stop once "
        "more than 5 cycles in a row miss a frame", "ride-through",
        {"channel": "sensors", "rate": 0.01, "burst": 1, "duration_s": 0.5}),
    "can-frame-delay": FaultSpec(
        "the devices' cyclic frames on a channel arrive `delay_cycles` cycles late (after the next "
        "SYNC): stale board frames are counted and skipped, the cycle's values held; safe-stop if "
        "it lasts more than 5 cycles", "ride-through",
        {"channel": "sensors", "delay_cycles": 1, "duration_s": 0.003}),
    "bus-off": FaultSpec(
        "the devices on a channel go bus-off: nothing more from them (amplifiers apply their "
        "communication-loss reaction)", "safe-stop", {"channel": "sensors"}),
    "stuck-encoder": FaultSpec(
        "a board's encoder angle freezes at its last value, status still good", "safe-stop",
        {"axis": "pitch"}, needs="boards"),
    "gyro-bias-step": FaultSpec("a board's gyro output steps by `bias_rad_s` and stays", "degrade",
                                {"axis": "pitch", "bias_rad_s": 1.0e-3}, needs="boards"),
    "gyro-noise-burst": FaultSpec("a board's gyro gets extra white noise of σ `sigma_rad_s` for "
                                  "`duration_s`", "degrade",
                                  {"axis": "pitch", "sigma_rad_s": 1.0e-3, "duration_s": 0.2}, needs="boards"),
    "axis-limit": FaultSpec(
        "an amplifier's output stage adds `offset_V` to every command (clamped to its limit): the "
        "axis runs into its angle limit", "safe-stop", {"axis": "pitch", "offset_V": 30.0}),
    "serial-garbage": FaultSpec(
        "line noise: `count` lines of `bytes` noise bytes from a serial device (turntable: one "
        "reply in each of the next `count` commands); counted and skipped or resent", "ride-through",
        {"device": "autocollimator", "bytes": 16, "count": 3}, needs="serial"),
    "turntable-silent": FaultSpec(
        "the turntable stops answering for the next `commands` command lines (0: for good); up to "
        "the driver's retries (2) are resent and ridden through, beyond that DeviceTimeout",
        "safe-stop", {"commands": 0}, needs="turntable"),
    "interlock-open": FaultSpec("the turntable's safety interlock opens", "safe-stop", {}, needs="turntable"),
    "autocollimator-signal-loss": FaultSpec(
        "the autocollimator loses the beam: its readings are flagged invalid", "degrade",
        {"duration_s": 0.5}, needs="autocollimator"),
}
AMPLIFIER_KINDS = ("overcurrent", "overvoltage", "overtemperature")
# parameter → its choices (tuple of words) or (type, minimum, maximum); None = unbounded
PARAM_KINDS = {
    "axis": AXES, "kind": AMPLIFIER_KINDS, "channel": ("actuators", "sensors"),
    "device": ("turntable", "autocollimator"),
    "at_s": (float, 0.0, None), "duration_s": (float, 0.0, None), "rate": (float, 0.0, 1.0),
    "burst": (int, 1, None), "delay_cycles": (int, 1, None), "bytes": (int, 1, 4096),
    "count": (int, 1, None), "commands": (int, 0, None), "sigma_rad_s": (float, 0.0, None),
    "bias_rad_s": (float, None, None), "offset_V": (float, None, None),
}


@dataclass
class ScheduledFault:
    name: str
    at_s: float
    params: dict

    def describe(self) -> dict:
        return {"name": self.name, "at_s": self.at_s, **self.params}


def _coerce(name: str, key: str, value):
    where = f"fault {name}: {key}"
    kind = PARAM_KINDS[key]
    if isinstance(kind[0], str):
        if value not in kind:
            raise UsageError(f"{where}: unknown {key} {value!r}; expected one of {', '.join(kind)}")
        return value
    number_type, low, high = kind
    try:
        number = float(value)
        if number_type is int:
            if number != int(number):
                raise ValueError(value)
            number = int(number)
    except (TypeError, ValueError, OverflowError):
        what = "a whole number" if number_type is int else "a number"
        raise UsageError(f"{where}: expected {what}, got {value!r}") from None
    if not math.isfinite(number):
        raise UsageError(f"{where}: expected a finite number, got {value!r}")
    if (low is not None and number < low) or (high is not None and number > high):
        bounds = f"≥ {low}" if high is None else f"in [{low}, {high}]"
        raise UsageError(f"{where}: expected a number {bounds}, got {value!r}")
    return number


def make_fault(name: str, values: dict) -> ScheduledFault:
    """A validated scheduled fault; UsageError names the fault and the bad field."""
    if name not in FAULTS:
        raise UsageError(f"unknown fault {name!r}; known: {', '.join(FAULTS)} (see `arssp-hil faults list`)")
    spec = FAULTS[name]
    values = dict(values)
    at_s = _coerce(name, "at_s", values.pop("at_s", 0.0))
    unknown = sorted(set(values) - set(spec.params))
    if unknown:
        known = ", ".join(["at_s", *spec.params]) or "at_s"
        raise UsageError(f"fault {name}: unknown parameter {unknown[0]!r}; known: {known}")
    params = {key: _coerce(name, key, values.get(key, default)) for key, default in spec.params.items()}
    return ScheduledFault(name, at_s, params)


def parse_cli_fault(text: str) -> ScheduledFault:
    """`NAME:KEY=VALUE,...` (e.g. `board-mute:at_s=0.8,axis=roll`) → a ScheduledFault."""
    name, _, rest = text.partition(":")
    values = {}
    for item in filter(None, rest.split(",")):
        key, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--fault {text!r}: expected NAME:KEY=VALUE,..., e.g. board-mute:at_s=0.8,axis=pitch")
        values[key.strip()] = value.strip()
    return make_fault(name.strip(), values)


def schedule_from(profile_faults, cli_faults) -> list[ScheduledFault]:
    """The run's fault schedule: the profile's `faults` list plus `--fault` options, by time."""
    faults = []
    for i, entry in enumerate(profile_faults):
        values = dict(entry)
        name = values.pop("name", None)
        if not isinstance(name, str):
            raise UsageError(f"faults[{i}].name: missing or not a string")
        faults.append(make_fault(name, values))
    faults += [parse_cli_fault(text) for text in cli_faults]
    return sorted(faults, key=lambda f: f.at_s)


def check_applicable(schedule, backend: str, has_instruments: bool) -> None:
    """Refuse, before anything starts, a fault whose twin this run will not have (`backend`: bare,
    virtual or external)."""
    for fault in schedule:
        needs = FAULTS[fault.name].needs
        why = None
        if backend == "external":
            why = "an external backend's devices are not twins in this process (inject faults on the virtual bench)"
        elif needs == "can" and backend == "bare":
            why = "--bare runs have no CAN twins"
        elif needs not in ("can", "boards") and not has_instruments:
            why = "this protocol uses no serial instruments"
        if why:
            raise UsageError(f"fault {fault.name} needs the virtual {needs} twin: {why}")


def describe_faults() -> list[tuple[str, str, str, str]]:
    """(name, parameters with defaults, reaction, description) per fault, for `arssp-hil faults list`."""
    rows = []
    for name, spec in FAULTS.items():
        params = ", ".join(["at_s=0"] + [f"{k}={v}" for k, v in spec.params.items()])
        rows.append((name, params, spec.reaction, spec.description))
    return rows


# the instrument twins' fault hooks (a model's twin may lack them: the fault is refused before the run)
_TWIN_HOOKS = {("serial-garbage", "turntable"): "garble_replies",
               ("serial-garbage", "autocollimator"): "send_garbage",
               ("turntable-silent", "turntable"): "go_silent",
               ("interlock-open", "turntable"): "open_interlock",
               ("autocollimator-signal-loss", "autocollimator"): "set_signal"}


class FaultInjector:
    """A loop hook applying each scheduled fault to the twins once the bench's time reaches it.

    `applied` lists what was injected (time, parameters, reaction); a link fault's entry also has
    `effects`, the frames it dropped, delayed or blocked, counted live by the rig — the record's
    account of every missing or stale frame the fault caused.
    """

    def __init__(self, schedule, targets: dict):
        self.pending = list(schedule)
        self.targets = targets  # `can` (the CanRig), `turntable`, `autocollimator` twins; None: absent
        self.applied: list[dict] = []
        self._restore: list[tuple[float, object]] = []
        for fault in self.pending:
            self._target(fault)  # refuse a fault this bench cannot take before the run starts

    def _target(self, fault: ScheduledFault):
        needs = FAULTS[fault.name].needs
        if needs == "serial":
            needs = fault.params["device"]
        target = self.targets[needs]
        if target is None:
            raise UsageError(f"fault {fault.name} needs the virtual {needs} twin, which this run does not "
                             "have (--bare runs have no CAN twins, an external backend has no twins in "
                             "this process)")
        hook = _TWIN_HOOKS.get((fault.name, needs))
        if hook is not None and not callable(getattr(target, hook, None)):
            raise UsageError(f"fault {fault.name}: the {needs} model's twin ({type(target).__name__}) has no "
                             f"`{hook}` to inject it with")
        return target

    def __call__(self, loop) -> None:
        t = loop.t_s
        while self._restore and t >= self._restore[0][0] - 1e-9:
            self._restore.pop(0)[1]()
        while self.pending and t >= self.pending[0].at_s - 1e-9:
            fault = self.pending.pop(0)
            entry = {"t_s": t, **fault.describe(), "reaction": FAULTS[fault.name].reaction}
            effects = self._apply(fault, loop)
            if effects is not None:
                entry["effects"] = effects
            self.applied.append(entry)

    def _later(self, t_s: float, action) -> None:
        self._restore.append((t_s, action))
        self._restore.sort(key=lambda item: item[0])

    def _apply(self, fault: ScheduledFault, loop) -> dict | None:
        """Apply `fault` before the loop's next SYNC; a link fault's live effect counters."""
        target, p, t = self._target(fault), fault.params, loop.t_s
        next_cycle = loop.cycle + 1  # the rig cycle the next SYNC starts
        name = fault.name
        if name == "amplifier-fault":
            target.inject_fault(p["axis"], p["kind"])
        elif name == "amplifier-mute":
            target.inject_fault(p["axis"], "mute")
        elif name == "amplifier-sto":
            target.inject_fault(p["axis"], "sto")
        elif name in ("board-mute", "counter-jump", "stuck-encoder"):
            target.inject_fault(p["axis"], name)
        elif name in ("can-frame-loss", "can-frame-delay"):
            from arssp_hil.sim.can_faults import Window, cycles_for

            end = next_cycle + cycles_for(p["duration_s"], loop.dt_s)
            window = (Window("loss", next_cycle, end, rate=p["rate"], burst=p["burst"]) if name == "can-frame-loss"
                      else Window("delay", next_cycle, end, delay_cycles=p["delay_cycles"]))
            return target.link(p["channel"]).add(window).stats
        elif name == "bus-off":
            target.bus_off(p["channel"], next_cycle)
        elif name == "gyro-bias-step":
            target.boards[p["axis"]].extra_gyro_bias_rad_s += p["bias_rad_s"]
        elif name == "gyro-noise-burst":
            board = target.boards[p["axis"]]
            board.burst_sigma_rad_s = p["sigma_rad_s"]
            self._later(t + p["duration_s"], lambda: setattr(board, "burst_sigma_rad_s", 0.0))
        elif name == "axis-limit":
            target.amplifiers[p["axis"]].output_offset_V = p["offset_V"]
        elif name == "serial-garbage":
            if p["device"] == "turntable":
                target.garble_replies(p["count"], p["bytes"])
            else:
                target.send_garbage(p["count"], p["bytes"])
        elif name == "turntable-silent":
            target.go_silent(p["commands"])
        elif name == "interlock-open":
            target.open_interlock()
        elif name == "autocollimator-signal-loss":
            target.set_signal(False)
            self._later(t + p["duration_s"], lambda: target.set_signal(True))
        return None
