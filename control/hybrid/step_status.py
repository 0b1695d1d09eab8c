"""The C step's status and supervision event values that its logs carry, read from ``enum
fp_status`` and ``enum fp_event`` of controller_c/forgepath_controller.h itself (the library is
built from that header), so that no second copy of them has to be kept equal."""

import re
from pathlib import Path

_HEADER = Path(__file__).with_name("controller_c") / "forgepath_controller.h"
_TEXT = _HEADER.read_text(encoding="utf-8")


def _enum(name: str, prefix: str) -> dict[str, int]:
    body = re.search(rf"enum {name} \{{(.*?)\}};", _TEXT, re.S).group(1)
    return {key: int(value) for key, value in re.findall(rf"{prefix}(\w+) = (\d+)", body)}


_VALUES = _enum("fp_status", "FP_")

QP_FAILED = _VALUES["QP_FAILED"]  # the QP failed this step: the fallback held the torque last sent
STOPPING = _VALUES["STOPPING"]  # the protective stop (after failures_before_stop failures, or an event)

# fp_event value -> its name in logs, metrics and docs ("force_limit", ...; 0, none, left out)
EVENT_KINDS = {value: key.lower() for key, value in _enum("fp_event", "FP_EVENT_").items() if value != 0}
