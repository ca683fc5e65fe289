"""Every frame the virtual devices send has a DLC equal to its data length (SocketCAN and the rig
hide a mismatch; python-can udp_multicast refuses the frame)."""

from arssp_hil.drivers.can_channel import CanChannel
from conftest import run_cli as run

SHORT = ["--set", "protocols.paper-sim.duration_s=0.2", "--set", "protocols.paper-sim.coupling_window_s=[0.1,0.2]"]


def test_every_twin_frame_on_the_in_process_rig_has_dlc_equal_to_its_length(tmp_path, monkeypatch):
    sent = []
    original = CanChannel.send

    def recording(self, msg):
        if self.name.startswith("twin-"):
            sent.append((msg.arbitration_id, msg.dlc, len(msg.data)))
        return original(self, msg)

    monkeypatch.setattr(CanChannel, "send", recording)
    _, record = run(tmp_path, "frames", "paper-sim", "--controller", "smc", "--decoupling", "on",
                    "--set", "devices.amplifiers.mode=cst", *SHORT)
    assert record["exit_code"] in (0, 1)
    ids = {can_id for can_id, _, _ in sent}
    assert {0x101, 0x102, 0x103, 0x181, 0x701, 0x581, 0x111} <= ids  # boards, TPDO, boot-up, SDO, identity
    wrong = sorted({(hex(can_id), dlc, n) for can_id, dlc, n in sent if dlc != n})
    assert wrong == []
