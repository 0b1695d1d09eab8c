"""The C step's status values that its logs carry, read from ``enum fp_status`` of
controller_c/forgepath_controller.h itself (the library is built from that header), so that no
second copy of them has to be kept equal."""

import re
from pathlib import Path

_HEADER = Path(__file__).with_name("controller_c") / "forgepath_controller.h"
_ENUM = re.search(r"enum fp_status \{(.*?)\};", _HEADER.read_text(encoding="utf-8"), re.S)
_VALUES = {name: int(value) for name, value in re.findall(r"FP_(\w+) = (\d+)", _ENUM.group(1))}

QP_FAILED = _VALUES["QP_FAILED"]  # the QP failed this step: the fallback held the torque last sent
STOPPING = _VALUES["STOPPING"]  # the protective stop (after failures_before_stop failures, or an event)
