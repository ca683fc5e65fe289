"""A canopen network for the twins whose periodic messages run on virtual time (the SYNC count).

canopen's `NmtSlave` sends heartbeats with `Network.send_periodic`, a wall-clock timer thread. The
twins have no wall clock (SPEC §5): here `send_periodic` returns a task that `tick()` fires every
`round(period / dt_s)` SYNCs, so a 100 ms heartbeat at 1 kHz goes out every 100th SYNC whatever the
host's speed. `tick()` is called once per period by `CanRig`: per actuators SYNC, or on the monotonic
clock when the rig keeps wall time (then the tasks' periods are wall-clock periods).
"""

from arssp_hil.drivers.can_channel import CanChannel, CanopenNetwork


class _CycleTask:
    """Stand-in for canopen's PeriodicMessageTask: `stop()`, `update(data)`, fired by `tick()`."""

    def __init__(self, network: "VirtualTimeNetwork", can_id: int, data, period_cycles: int):
        self.network, self.can_id, self.data = network, can_id, bytes(data or b"")
        self.period_cycles = period_cycles
        self.elapsed = 0

    def stop(self) -> None:
        if self in self.network.tasks:
            self.network.tasks.remove(self)

    def update(self, data) -> None:
        self.data = bytes(data)


class VirtualTimeNetwork(CanopenNetwork):
    """`CanopenNetwork` whose `send_periodic` counts SYNCs instead of seconds."""

    def __init__(self, channel: CanChannel, dt_s: float, lock=None):
        super().__init__(channel)
        self.dt_s = dt_s
        self.tasks: list[_CycleTask] = []
        self._lock = lock  # held while the nodes handle a frame (the wall-clock rig's ticker holds it too)
        if lock is not None:  # else canopen's own notify, with no layer between: every twin frame
            self.notify = self._notify_locked

    def _notify_locked(self, can_id: int, data, timestamp: float) -> None:
        with self._lock:
            super().notify(can_id, data, timestamp)

    def send_periodic(self, can_id: int, data, period: float, remote: bool = False) -> _CycleTask:
        task = _CycleTask(self, can_id, data, max(1, round(period / self.dt_s)))
        self.tasks.append(task)
        return task

    def tick(self) -> None:
        """One SYNC period has passed: send every task that is due."""
        for task in list(self.tasks):
            task.elapsed += 1
            if task.elapsed >= task.period_cycles:
                task.elapsed = 0
                self.send_message(task.can_id, task.data)
