"""What Python reads of the C step's header, controller_c/forgepath_controller.h itself (the
library is built from it), so that no second copy has to be kept equal: the status and
supervision event values its logs carry (``enum fp_status``, ``enum fp_event``), and the fields
of a joint's stop profile (``fp_stop_profile``, all doubles)."""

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


def _double_fields(struct: str) -> list[str]:
    body = re.search(rf"typedef struct \{{([^{{}}]*)\}} {struct};", _TEXT).group(1)
    fields = []
    for declaration in re.sub(r"/\*.*?\*/", "", body, flags=re.S).split(";"):
        if declaration.strip():
            kind, names = declaration.split(None, 1)
            if kind != "double":
                raise ValueError(f"{struct} holds a {kind}: only doubles are read")
            fields += [name.strip() for name in names.split(",")]
    return fields


STOP_PROFILE_FIELDS = tuple(_double_fields("fp_stop_profile"))  # in order, as fp_stop_plan fills them
