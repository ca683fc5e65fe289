"""Instrument models as plug-ins: a turntable of its own wire dialect is one module (its driver, its
twin, its model) and one registration (an entry point in group `arssp_hil.turntables`), chosen by
`devices.turntable.model`; a run then speaks that dialect end to end. An object registered there
that is no model is refused when the profile loads."""

import json
import os
import subprocess
import sys

import pytest

from arssp_hil import plugins
from arssp_hil.cli import main
from arssp_hil.drivers.autocollimator import Autocollimator
from arssp_hil.drivers.device_models import DeviceModels, TurntableModel
from arssp_hil.drivers.serial_tables import turntable_table
from arssp_hil.drivers.serial_autocollimator import AutocollimatorDriver
from arssp_hil.drivers.serial_turntable import TurntableDriver
from arssp_hil.drivers.turntable import Turntable
from arssp_hil.errors import ProfileError
from arssp_hil.profile import load_profile
from arssp_hil.sim.twins import AutocollimatorTwinBase, TurntableTwinBase

# The new model: the built-in grammar with every keyword under a `LAB:` prefix (so no line of the
# built-in dialect would be understood), its twin identifying itself as LAB-TABLE-2, logging each
# line it receives to $LABTABLE_LOG.
PLUGIN = '''
"""A turntable speaking the LAB: dialect: its driver, its twin and its model."""

import copy
import os

from arssp_hil.drivers.device_models import TurntableModel
from arssp_hil.drivers.serial_tables import TurntableTable
from arssp_hil.drivers.serial_turntable import TurntableDriver
from arssp_hil.sim.serial_turntable import TurntableTwin

_DATA = copy.deepcopy(TurntableTable().data)
for _spec in _DATA["commands"].values():
    _spec["send"] = "LAB:" + _spec["send"]
LAB_TABLE = TurntableTable(_DATA)


class LabDriver(TurntableDriver):
    @classmethod
    def from_config(cls, config, port=None, table=None):
        return super().from_config(config, port=port, table=LAB_TABLE)


class LabTwin(TurntableTwin):
    def __init__(self, table=None, **kwargs):
        super().__init__(table=LAB_TABLE, **kwargs)

    def _on_line(self, raw):
        with open(os.environ["LABTABLE_LOG"], "a", encoding="ascii") as log:
            log.write(raw.decode("ascii", "replace").strip() + "\\n")
        super()._on_line(raw)

    def _do_identify(self):
        return {**super()._do_identify(), "maker": "LAB", "model": "LAB-TABLE-2"}


MODEL = TurntableModel(LabDriver, LabTwin)
'''


def _distribution(tmp_path, module: str, text: str, entry: str):
    """`module` (its source `text`) and its registration `entry` (`name = module:OBJECT` in group
    arssp_hil.turntables), as an installed distribution on a path entry of its own: that entry."""
    site = tmp_path / "site"
    info = site / f"{module}-1.0.dist-info"
    info.mkdir(parents=True)
    (site / f"{module}.py").write_text(text)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[arssp_hil.turntables]\n{entry}\n")
    return site


def test_a_turntable_model_registered_by_one_module_runs_a_protocol_in_its_own_dialect(tmp_path):
    site = _distribution(tmp_path, "labtable", PLUGIN, "lab-table = labtable:MODEL")
    log = tmp_path / "lines.txt"
    path = [str(site), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path), "LABTABLE_LOG": str(log)}
    out = tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "arssp_hil", "run", "pointing-accuracy", "--profile", "sim", "--bare", "--quiet",
         "--out", str(out), "--set", "devices.turntable.model=lab-table",
         "--set", "protocols.pointing-accuracy.axes=[pitch]", "--set", "protocols.pointing-accuracy.beta_deg=[1]",
         "--set", "protocols.pointing-accuracy.settle_s=0.2"],
        env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    record = json.loads((out / "record.json").read_text())
    variant = record["variants"][0]
    assert variant["devices"]["turntable"]["model"] == "LAB-TABLE-2"  # the twin, read by the driver
    assert variant["turntable_end_state"]["interlock"] == "open"  # the safe stop, in the new dialect
    assert len(variant["steps"]) == 1
    lines = log.read_text().splitlines()
    keywords = {line.split(" ", 1)[0] for line in lines}
    assert {"LAB:*IDN?", "LAB:POS?", "LAB:STAT?", "LAB:ILK?", "LAB:MODE", "LAB:POS"} <= keywords
    assert all(line.startswith("LAB:") for line in lines)  # nothing of the built-in dialect was sent
    assert variant["serial_counters"]["turntable"]["commands"] >= len(lines) > 20


def test_the_built_in_models_are_the_default_and_implement_the_interfaces():
    models = DeviceModels.from_profile(load_profile("sim").data)
    assert models.turntable.driver is TurntableDriver and issubclass(TurntableDriver, Turntable)
    assert models.autocollimator.driver is AutocollimatorDriver and issubclass(AutocollimatorDriver, Autocollimator)
    assert issubclass(models.turntable.twin, TurntableTwinBase)
    assert issubclass(models.autocollimator.twin, AutocollimatorTwinBase)


def test_a_models_own_command_table_is_spoken_unless_the_profile_names_one(tmp_path):
    data = turntable_table().data
    for name, limit in (("own", 30.0), ("profile", 20.0)):
        (tmp_path / f"{name}.yaml").write_text(json.dumps({**data, "limits": {**data["limits"], "angle_deg": limit}}))
    model = TurntableModel(TurntableDriver, object, commands=str(tmp_path / "own.yaml"))
    assert model.table({}).limits["angle_deg"] == 30.0
    assert model.table({"commands": str(tmp_path / "profile.yaml")}).limits["angle_deg"] == 20.0
    assert TurntableModel(TurntableDriver, object).table({}) is turntable_table()


def test_a_registered_object_that_is_no_model_is_refused(tmp_path, monkeypatch):
    site = _distribution(tmp_path, "notamodel", "THING = 42\n", "thing = notamodel:THING")
    monkeypatch.syspath_prepend(str(site))
    plugins.forget()
    try:
        with pytest.raises(ProfileError) as info:
            load_profile("sim", ["devices.turntable.model=thing"])
        assert ("devices.turntable.model: 'thing' is registered as an object of type int, not a TurntableModel"
                in str(info.value))
    finally:
        monkeypatch.undo()
        plugins.forget()


def test_a_fault_the_models_twin_cannot_take_is_refused_before_the_run(tmp_path, monkeypatch, capsys):
    quiet = ("from arssp_hil.drivers.device_models import TurntableModel\n"
             "from arssp_hil.drivers.serial_turntable import TurntableDriver\n"
             "from arssp_hil.sim.serial_turntable import TurntableTwin\n\n\n"
             "class QuietTwin(TurntableTwin):\n    go_silent = None\n\n\n"
             "MODEL = TurntableModel(TurntableDriver, QuietTwin)\n")
    monkeypatch.syspath_prepend(str(_distribution(tmp_path, "quiettable", quiet, "quiet = quiettable:MODEL")))
    plugins.forget()
    try:
        code = main(["run", "pointing-accuracy", "--bare", "--quiet", "--out", str(tmp_path / "run"),
                     "--set", "devices.turntable.model=quiet", "--fault", "turntable-silent:at_s=0.1"])
    finally:
        monkeypatch.undo()
        plugins.forget()
    err = capsys.readouterr().err
    assert code == 2 and "fault turntable-silent: the turntable model's twin (QuietTwin) has no `go_silent`" in err
    assert "Traceback" not in err
