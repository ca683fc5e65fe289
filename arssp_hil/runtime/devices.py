"""`arssp-hil devices check`: find and identify every device of a profile, a table of their state.

On a virtual profile the twins are started in this process first, so the check exercises the same
drivers and wire protocols as on the rig. CAN: each amplifier is booted (NMT reset communication,
boot-up, device type by SDO), its identity (0x1018, 0x1008, 0x100A), NMT and CiA 402 states and
error register are read, and a dry run uploads every object a run would write, read or map on it
(its object map, in its mode and in cyclic synchronous position; `AmplifierDriver.check_objects`)
without writing or enabling: an amplifier lacking any is an `INCOMPLETE` row naming them all (an
optional object it lacks is named in its row with what a run does without it). The
sensor boards are asked for their identity frames and sampled with one SYNC. Serial: the turntable
and the autocollimator are identified.
On an external profile every CAN channel and serial port is looked for first; a missing one is a
`missing` row naming it (and, for a channel, the node and board IDs it should carry).
Exit 0 when every device answered with everything a run needs, 3 when one did not (each row says why).
"""

from __future__ import annotations

import os
import sys
from contextlib import ExitStack

from rich.console import Console
from rich.table import Table

from arssp_hil import AXES
from arssp_hil.control.nominal import axis_nominals
from arssp_hil.drivers.can_bench import BenchCan
from arssp_hil.drivers.can_cia402 import MODE_CYCLIC_SYNC_POSITION
from arssp_hil.drivers.device_models import DeviceModels
from arssp_hil.errors import BenchError
from arssp_hil.runtime.instruments import SERIAL_DEVICES
from arssp_hil.runtime.presence import missing_can, serial_ports


def check_devices(profile) -> int:
    data = profile.data
    models = DeviceModels.from_profile(data)
    with ExitStack() as stack:
        if data["backend"] == "virtual":
            from arssp_hil.sim.bench import VirtualBench

            sim = stack.enter_context(VirtualBench(data, models=models))
            ports, problems = {name: getattr(sim, name).slave_path for name in SERIAL_DEVICES}, []
        else:
            problems = missing_can(data)
            ports = serial_ports(data, problems)
        rows = [("missing", device, why) for device, why in problems]
        if not any(device.startswith("CAN channel") for device, _ in problems):
            rows += _can_rows(stack.enter_context(BenchCan(data, motors=axis_nominals(data))), data)
        rows += _serial_rows(data, ports, models)
    table = Table(title=f"devices of profile {profile.name}", title_justify="left")
    for col in ("state", "device", "details"):
        table.add_column(col)
    for row in rows:
        table.add_row(*row)
    wide = not sys.stdout.isatty() and "COLUMNS" not in os.environ  # a log or a pipe: 132 columns
    Console(highlight=False, soft_wrap=True, width=132 if wide else None).print(table)
    return 0 if all(r[0] == "ok" for r in rows) else 3


def _can_rows(bench: BenchCan, data: dict) -> list[tuple[str, str, str]]:
    rows = []
    for amp in bench.amplifiers:
        where = f"amplifier node {amp.node_id} ({amp.axis})"
        try:
            amp.boot()
            identity = amp.identity()
            state = (f"NMT {amp.node.nmt.state}, CiA 402 {amp.state()}, "
                     f"error register 0x{int(amp.read(0x1001)):02X}; "
                     f"{identity['device_name'] or 'device name —'}, serial "
                     f"0x{identity['serial']:08X}, software {identity['software_version'] or '—'}")
            lacking = amp.check_objects((MODE_CYCLIC_SYNC_POSITION,))
            if amp.absent_optional:
                state += "; " + "; ".join(amp.absent_optional.values())
            if lacking:
                rows.append(("INCOMPLETE", where, f"{state}; {len(lacking)} objects a run on object map "
                                                  f"{amp.object_map.name} needs, missing or wrong: "
                                                  f"{'; '.join(lacking)}"))
            else:
                rows.append(("ok", where, f"{state}; object map {amp.object_map.name} complete"))
        except BenchError as exc:
            rows.append(("NO ANSWER", where, str(exc)))
    identities = bench.boards.identities()
    cycle = bench.sync()
    sample = bench.collect(cycle, 0.5)
    for i, axis in enumerate(AXES):
        where = f"sensor board {data['devices']['sensor_boards']['board_ids'][axis]} ({axis})"
        ident = identities[axis]
        ident_text = (f"no identity ({ident['error']})" if "error" in ident else
                      f"serial 0x{ident['serial']:08X}, firmware {ident['firmware']}")
        if f"board:{axis}" in sample.missing:
            rows.append(("NO ANSWER", where, f"no frame within 0.5 s of SYNC; {ident_text}"))
        else:
            rows.append(("ok", where, f"encoder {sample.encoder_rad[i]:+.6f} rad, gyro "
                                      f"{sample.gyro_rad_s[i]:+.6f} rad/s; {ident_text}"))
    return rows


def _serial_rows(data: dict, ports: dict, models: DeviceModels) -> list[tuple[str, str, str]]:
    rows = []
    for name, model in (("turntable", models.turntable), ("autocollimator", models.autocollimator)):
        if name not in ports:
            continue
        where = f"{name} {ports[name]}"
        try:
            driver = model.open(data["devices"][name], ports[name])
        except BenchError as exc:
            rows.append(("NO ANSWER", where, str(exc)))
            continue
        try:
            info = driver.identify()
            rows.append(("ok", where, ", ".join(f"{k} {v}" for k, v in info.items() if k != "port")))
        except BenchError as exc:
            rows.append(("NO ANSWER", where, str(exc)))
        finally:
            driver.close()
    return rows
