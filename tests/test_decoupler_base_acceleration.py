"""Why decoupling raises pointing's dynamic residual on the continuous turntable twin (issue #16
part 3, docs/control.md "The continuous table"): the paper's decoupler is joint-space — its bias
torque h(θ, θ', ω_b, ω_b') holds the base acceleration's share, the torque that would carry a frame
along with the base, which a frame held still in inertial space does not need. Pinned as measured:
with friction and gyro noise off decoupling raises the residual while the base turns, and with the
decoupler's ω_b' taken as 0 (a counter-experiment, not the code) it lowers it."""

import pytest

from arssp_hil.model.dynamics import GimbalDynamics
from conftest import run_cli as run

QUIET_BENCH = ["pointing-accuracy", "--bare", "--decoupling", "compare",
               "--set", "protocols.pointing-accuracy.beta_deg=[-2,2]",
               "--set", "sensors.gyro_noise_rad_s=0", "--set", "plant.friction_enabled=false"]


def _dynamic_rms(tmp_path, name):
    _, record = run(tmp_path, name, *QUIET_BENCH)
    off, on = ({m["name"]: m["value"] for m in v["measurements"]} for v in record["variants"])
    return {axis: (off[f"{axis}_pointing_dynamic_rms_arcsec"], on[f"{axis}_pointing_dynamic_rms_arcsec"])
            for axis in ("pitch", "roll")}


@pytest.mark.slow
def test_the_decouplers_base_acceleration_share_raises_the_dynamic_residual(tmp_path, monkeypatch):
    as_built = _dynamic_rms(tmp_path, "as-built")
    bias_and_mass_rows = GimbalDynamics.bias_and_mass_rows
    monkeypatch.setattr(GimbalDynamics, "bias_and_mass_rows",   # only the decoupler calls it
                        lambda self, q, qd, wb, wbd: bias_and_mass_rows(self, q, qd, wb, (0.0, 0.0, 0.0)))
    without = _dynamic_rms(tmp_path, "without-wb-dot")
    print(as_built, without)
    for axis in ("pitch", "roll"):
        off, on = as_built[axis]
        assert on > 1.3 * off, (axis, as_built)          # measured: pitch 1.45 → 2.44″, roll 1.10 → 2.91″
        assert without[axis][0] == off                    # decoupling off: the decoupler does not act
        assert without[axis][1] < 0.4 * off, (axis, without)   # measured: 1.45 → 0.26″, 1.10 → 0.26″
