"""The built-in instrument models, registered in pyproject.toml (`drivers/device_models.py`):
`acutrol` — the ACUTROL-style two-axis turntable of drivers/turntable_commands.yaml, and
`normat5000` — the NORMAT5000 autocollimator of drivers/autocollimator_lines.yaml; each its
serial driver and its twin on a pty."""

from arssp_hil.drivers.device_models import AutocollimatorModel, TurntableModel
from arssp_hil.drivers.serial_autocollimator import AutocollimatorDriver
from arssp_hil.drivers.serial_turntable import TurntableDriver

from .serial_autocollimator import AutocollimatorTwin
from .serial_turntable import TurntableTwin

ACUTROL = TurntableModel(TurntableDriver, TurntableTwin)
NORMAT5000 = AutocollimatorModel(AutocollimatorDriver, AutocollimatorTwin)
