"""The external backend over SocketCAN (SPEC §5): `arssp-hil sim serve --profile vcan` in one process,
`arssp-hil run … --profile vcan` in another, over vcan0/vcan1 and ptys — and the same run on the
in-process bench (`sim` profile), which it must agree with. Every other protocol's cross-process
comparison runs on udp_multicast in the main suite (tests/runtime/test_external_udp_protocols.py); this one
is the representative that needs the kernel's SocketCAN (run tools/vcan-vm): one variant, since the
VM emulates its CPU (the udp test runs two, the served plant restarting between them)."""

import os

import pytest

import external_agreement as agree
from sim_serve import run_beside

pytestmark = [pytest.mark.socketcan,
              pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"), reason="no vcan0 here (run tools/vcan-vm)")]


def test_paper_sim_external_agrees_with_in_process(sim_serve, tmp_path):
    served = sim_serve("vcan", clock="sync")
    assert "CAN actuators: socketcan:vcan0" in served.banner and "CAN sensors: socketcan:vcan1" in served.banner
    agree.paper_sim_agrees(*run_beside(served, tmp_path, "vcan", agree.PAPER_SIM_ONE))
