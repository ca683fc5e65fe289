"""`CanRig`: the three virtual amplifiers and three virtual boards on the profile's CAN channels,
driven by one plant that advances exactly one step per actuators SYNC (SPEC §5).

On actuators SYNC k: every amplifier applies its last RPDO (`begin_cycle`, told the plant time and
its axis's angle and rate at that SYNC), the plant steps once with those voltages, the state after
the step is kept as cycle k's sample, the amplifiers send TPDO1 (`end_cycle`) and the virtual-time
heartbeats tick. An amplifier OPERATION ENABLED in cyclic synchronous position moves its axis as
an ideal position drive: for that step the rig sets `plant.prescribed[j]` to the drive's
`trajectory` (a cubic Hermite over the period) and removes it again when the drive is not (only
the prescriptions the rig set itself; the plant clears its per-step cache at each step, so
changing `prescribed` between steps is safe). On sensors SYNC k the boards wait on a
condition variable until cycle k's sample exists, then answer from it; so the result is the same
whatever order the two receive threads run in. The rig counts SYNCs itself; its time is the SYNC
count (heartbeats every `heartbeat_ms / sample_time_s` SYNCs), never the wall clock.

In process the channels are `arssp_rig` buses (`rig_bus.py`): there are no receive threads, each
SYNC is handled inside the bench's `send` — the plant stepped, the TPDOs and board frames queued on
the bench's bus before the send returns. On SocketCAN (`sim serve`) or python-can `virtual` each
channel has its Notifier thread.

That is `clock="sync"`, the bench's lockstep: nothing moves until a master sends SYNC. With
`clock="wall"` the devices keep time like hardware (`arssp-hil sim serve --clock wall`): a thread
runs one period every `sample_time_s` of the monotonic clock — RPDOs applied and the drive monitors
(RPDO timeout, heartbeat consumer) counted at each tick, the plant and the serial twins advanced,
heartbeats sent — whether or not SYNCs come; a SYNC then only samples: the amplifiers send the
TPDO1s of the last tick and the boards the plant's latest state. Everything the ticker does runs
under the rig's lock, which also serializes the nodes' SDO and NMT handling (`VirtualTimeNetwork`).

NMT reset node / reset communication of any of its nodes (every bench start-up sends it) restarts
the rig when `on_reset` is set: the plant `on_reset()` returns, the SYNC count from zero, the
boards' noise re-seeded — a served rig then starts each run as an in-process one does.

Fault hooks (`runtime/faults.py`): `inject_fault` for one device, `link(channel)` for frame loss,
delay and bus-off on the twins' side of a channel (`can_faults`), applied by rig cycle.
"""

import logging
import threading
import time

from arssp_hil import AXES
from arssp_hil.drivers.can_channel import CanChannel, bus_key, profile_channel
from arssp_hil.drivers.can_sensor_boards import (IDENTITY_ALL_BOARDS, IDENTITY_REQUEST, SYNC_COB_ID,
                                                  identity_message, sensor_board_db)
from arssp_hil.model.motor import MotorParams

from .can_amplifier import EMCY_CODES, VirtualAmplifier
from .can_faults import LinkFaults, Window
from .can_network import VirtualTimeNetwork
from .can_sensor_board import VirtualSensorBoard, boards_for, gyro_truth

log = logging.getLogger(__name__)

AMPLIFIER_FAULTS = (*EMCY_CODES, "mute", "sto")
BOARD_FAULTS = {"board-mute": "mute", "counter-jump": "counter-jump", "gyro-fault": "gyro-fault",
                "encoder-fault": "encoder-fault", "stuck-encoder": "stuck-encoder"}
_KEEP_SAMPLES = 64


class CanRig:
    """Virtual CAN devices for profile `data` around `plant` (`step(u_V)`, `t_s`, `theta`,
    `theta_dot`, `prescribed`, `current_A`, `encoder_angles()`, `gyro_rates()`, `gyro_mean_rates()`: a `Plant` or a
    wrapper forwarding those); `seed` seeds the boards' noise."""

    PLANT_WAIT_S = 30.0  # a board gives up on a cycle whose actuators SYNC never came (a starved
    # host, e.g. a served rig in the emulated VM, can take seconds: answering late beats never)

    def __init__(self, data: dict, plant, *, seed: int = 0, clock: str = "sync"):
        if clock not in ("sync", "wall"):
            raise ValueError(f"CanRig clock {clock!r}: expected 'sync' or 'wall'")
        self.data, self.plant, self.seed, self.clock = data, plant, seed, clock
        self._gyro_truth = gyro_truth(data.get("sensors", {}))   # the plant method the gyros read
        self.dt_s = float(data["sample_time_s"])
        self.cycle = 0
        self._sensor_cycle = 0
        self._samples: dict[int, tuple[list[float], list[float]]] = {}
        self._cond = threading.Condition()
        self.channels: list[CanChannel] = []
        self.amplifiers: dict[str, VirtualAmplifier] = {}
        self.boards: dict[str, VirtualSensorBoard] = {}
        self.network: VirtualTimeNetwork | None = None
        self.links = {name: LinkFaults(name, seed) for name in ("actuators", "sensors")}
        self._prescribing: set[int] = set()  # axes whose plant.prescribed entry the rig set
        self.on_reset = None  # () -> the plant to step from now on, called on NMT reset (sim/bench.py)
        self.restarts = 0
        self._ticker: threading.Thread | None = None
        self._stop_ticker = threading.Event()
        self._latest_tpdos: list = []  # wall clock: each amplifier's TPDO1 of the last tick, sent on SYNC
        self.wall_periods_skipped = 0

    def start(self) -> "CanRig":
        """Open the twins' side of both channels and power the devices on (boot-up messages)."""
        dev = self.data["devices"]
        act, sen = dev["can"]["actuators"], dev["can"]["sensors"]
        actuators = profile_channel("twin-actuators", act).open()
        self.channels = [actuators]
        if bus_key(act) == bus_key(sen):
            sensors = actuators
        else:
            sensors = profile_channel("twin-sensors", sen).open()
            self.channels.append(sensors)
        self._sensors = sensors
        self.network = VirtualTimeNetwork(actuators, self.dt_s, lock=self._cond if self.clock == "wall" else None)
        motors = self.data["plant"]["motors"]
        for axis in AXES:
            self.amplifiers[axis] = VirtualAmplifier(
                self.network, int(dev["amplifiers"]["node_ids"][axis]), axis, MotorParams(**motors[axis]))
        self._new_boards()
        actuators.subscribe(0x000, self._on_nmt)  # routed before canopen's listener: before the nodes reboot
        actuators.subscribe(SYNC_COB_ID, self._on_actuators_sync)  # first: steps the plant
        sensors.subscribe(SYNC_COB_ID, self._on_sensors_sync)
        db = sensor_board_db()
        self._identity_request = db.get_message_by_name(IDENTITY_REQUEST)
        self._identity_messages = {axis: identity_message(db, board.board_id) for axis, board in self.boards.items()}
        sensors.subscribe(self._identity_request.frame_id, self._on_identity_request)
        for amp in self.amplifiers.values():
            amp.boot()
        if self.clock == "wall":
            self._ticker = threading.Thread(target=self._run_wall_clock, name="CanRig wall clock", daemon=True)
            self._ticker.start()
        return self

    def _new_boards(self) -> None:
        self.boards.update(boards_for(self.data, self.seed))

    def _on_identity_request(self, msg) -> None:
        """Each board named (or every board) answers with its identity frame."""
        if len(msg.data) != self._identity_request.length:
            return
        wanted = self._identity_request.decode(msg.data)["Board"]
        for axis, board in self.boards.items():
            message = self._identity_messages[axis]
            if message is not None and wanted in (IDENTITY_ALL_BOARDS, board.board_id):
                frame = board.identity_frame(message)
                if frame is not None:
                    self._sensors.send(frame)

    def _on_nmt(self, msg) -> None:
        """NMT reset node / reset communication for one of our nodes (or all): with `on_reset` set,
        a new plant from it, the SYNC count from zero and the boards' noise re-seeded."""
        data = msg.data
        node_ids = {amp.node_id for amp in self.amplifiers.values()}
        if (self.on_reset is None or len(data) != 2 or data[0] not in (0x81, 0x82)
                or (data[1] != 0 and data[1] not in node_ids)):
            return
        plant = self.on_reset()
        with self._cond:
            self.plant = plant
            self._prescribing.clear()
            self.cycle = self._sensor_cycle = 0
            self._samples.clear()
            self._new_boards()
            self.restarts += 1

    def stop(self) -> None:
        """Close the twins' channels (joins their receive threads). Idempotent."""
        self._stop_ticker.set()
        if self._ticker is not None:
            self._ticker.join()
        with self._cond:
            channels, self.channels = self.channels, []
            self._cond.notify_all()
        for channel in channels:
            channel.close()

    def __enter__(self) -> "CanRig":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def inject_fault(self, axis: str, kind: str) -> None:
        """Amplifier faults: overcurrent, overvoltage, overtemperature (EMCY at the next SYNC),
        mute, sto (SWITCH ON DISABLED at the next SYNC, no EMCY); board faults: board-mute, counter-jump, gyro-fault, encoder-fault."""
        if kind in AMPLIFIER_FAULTS:
            self.amplifiers[axis].inject_fault(kind)
        elif kind in BOARD_FAULTS:
            self.boards[axis].inject_fault(BOARD_FAULTS[kind])
        else:
            raise ValueError(f"unknown fault kind {kind!r}; expected one of "
                             f"{[*AMPLIFIER_FAULTS, *BOARD_FAULTS]}")

    def link(self, channel: str) -> LinkFaults:
        """The link faults of `actuators` or `sensors` (windows by rig cycle)."""
        return self.links[channel]

    def bus_off(self, channel: str, start_cycle: int) -> None:
        """From rig cycle `start_cycle` the devices on `channel` are off the bus: boards send
        nothing; amplifiers go silent and apply their communication-loss reaction (0x6007)."""
        self.links[channel].add(Window("bus-off", start_cycle, float("inf")))
        if channel == "actuators":
            for amp in self.amplifiers.values():
                amp.inject_fault("bus-off")

    def _send_pdo(self, frame) -> None:
        self.network.send_message(*frame)

    def _on_actuators_sync(self, msg) -> None:
        if self.clock == "sync":
            self._advance(lambda cycle, frame: self.links["actuators"].transmit(cycle, self._send_pdo, frame))
            self.network.tick()
            return
        with self._cond:  # wall clock: the TPDO1s of the last tick, sampled at this SYNC
            cycle, frames = self.cycle, list(self._latest_tpdos)
        for frame in frames:
            self.links["actuators"].transmit(cycle, self._send_pdo, frame)

    def _advance(self, send) -> None:
        """One control period: every amplifier applies its last RPDO and runs its monitors, the
        plant steps once, the new state is the cycle's sample, each amplifier's TPDO1 goes to
        `send(cycle, frame)`."""
        amps = list(self.amplifiers.values())
        plant = self.plant
        t_s, theta, rate = float(plant.t_s), plant.theta.tolist(), plant.theta_dot.tolist()
        u_V = [0.0, 0.0, 0.0]
        for j, amp in enumerate(amps):
            u_V[j] = amp.begin_cycle(t_s, theta[j], rate[j])
            if amp.trajectory is not None:
                plant.prescribed[j] = amp.trajectory
                self._prescribing.add(j)
            elif j in self._prescribing:
                del plant.prescribed[j]
                self._prescribing.discard(j)
        plant.step(u_V)
        current_A = plant.current_A.tolist()
        sample = (plant.theta.tolist(), getattr(plant, self._gyro_truth)().tolist())  # (rad, rad/s) by axis
        with self._cond:
            self.cycle += 1
            self._samples[self.cycle] = sample
            self._samples.pop(self.cycle - _KEEP_SAMPLES, None)
            self._cond.notify_all()
        self.links["actuators"].release(self.cycle)
        cycle = self.cycle
        for amp, i_A in zip(amps, current_A):
            amp.end_cycle(i_A, send=lambda frame: send(cycle, frame))

    def _run_wall_clock(self) -> None:
        """`clock="wall"`: one period at each `dt_s` deadline of the monotonic clock, absolute
        deadlines, the ticker sleeping until each — no catch-up burst after a stall: the periods it
        missed are skipped and counted (`wall_periods_skipped`), so on a slow host the devices fall
        behind real time but still answer SDO, NMT and SYNC between ticks."""
        deadline = time.monotonic()
        while not self._stop_ticker.is_set():
            deadline += self.dt_s
            lag = time.monotonic() - deadline
            skipped = int(lag / self.dt_s) + 1 if lag > 0 else 0
            self.wall_periods_skipped += skipped
            deadline += skipped * self.dt_s
            self._stop_ticker.wait(max(0.0, deadline - time.monotonic()))
            frames = []
            with self._cond:
                self._advance(lambda cycle, frame: frames.append(frame))
                self._latest_tpdos = frames
                for _ in range(1 + skipped):  # heartbeats keep wall time across skipped periods
                    self.network.tick()

    def _on_sensors_sync(self, msg) -> None:
        self._sensor_cycle += 1
        k = self._sensor_cycle
        counter = msg.data[0] if len(msg.data) else (k - 1) % 240 + 1
        with self._cond:
            if self.clock == "wall":  # the boards sample the plant's state now (after its first tick)
                k = max(self.cycle, 1)
            if k not in self._samples and not self._cond.wait_for(
                    lambda: k in self._samples or not self.channels, timeout=self.PLANT_WAIT_S):
                log.warning("sensor boards: no plant sample for cycle %d within %s s", k,
                            self.PLANT_WAIT_S)
            sample = self._samples.get(k)
        if sample is not None:
            angles, rates = sample
            link = self.links["sensors"]
            link.release(k)
            for i, axis in enumerate(AXES):
                frame = self.boards[axis].frame(counter, angles[i], rates[i])
                if frame is not None:
                    link.transmit(k, self._sensors.send, frame)
