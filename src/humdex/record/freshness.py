"""How old each recorded value is, so an episode never holds a stale value as if it were fresh.

Every value on the bus carries its writer's wall-clock stamp (int ms); a value left in Redis by
an earlier session (a teleop loop that exited minutes ago) still reads back, with its old stamp.
At each slot the recorder computes every value's age (record time minus its stamp; the camera
frame's from its arrival on the monotonic clock) and compares it with `max_age_ms`: a value
older than that, or one present without a stamp, is *stale*. Stale slots are named in the frame
(`stale`) and counted per episode, and an episode does not start while any present input is.

Stamps written on another machine are compared with this one's clock: keep the clocks in sync
(chrony/NTP) or raise the limit.
"""

from __future__ import annotations

import time

from humdex.bus import keys

#: recorded value -> the stamp field that dates it
STAMPED: dict[str, str] = {"action_body": "t_action", "state_body": "t_state"}
for _side in keys.SIDES:
    STAMPED[f"action_wuji_qpos_target_{_side}"] = f"t_action_wuji_hand_{_side}"
    STAMPED[f"state_wuji_hand_{_side}"] = f"t_state_wuji_hand_{_side}"
    STAMPED[f"hand_tracking_{_side}"] = f"t_hand_tracking_{_side}"
#: values that may carry no stamp of their own (HumDex hand tracking's is optional)
OPTIONAL_STAMP = {f"hand_tracking_{s}" for s in keys.SIDES}
CAMERA = "camera"


def value_ages_ms(
    values: dict,
    t_record_ms: int,
    camera_t_mono: float | None = None,
    mono_now: float | None = None,
) -> dict[str, float | None]:
    """Age in ms of every present value (None: present without a stamp); `camera` from the
    frame's monotonic arrival when given."""
    ages: dict[str, float | None] = {}
    for name, stamp_name in STAMPED.items():
        if values.get(name) is None:
            continue
        stamp = values.get(stamp_name)
        if isinstance(stamp, bool) or not isinstance(stamp, (int, float)):
            if name not in OPTIONAL_STAMP:
                ages[name] = None
            continue
        ages[name] = float(t_record_ms - stamp)
    if camera_t_mono is not None:
        now = time.monotonic() if mono_now is None else mono_now
        ages[CAMERA] = (now - camera_t_mono) * 1000.0
    return ages


def stale_names(ages: dict[str, float | None], max_age_ms: float) -> list[str]:
    """The values older than the limit or without a stamp, in a stable order."""
    return [name for name, age in ages.items() if age is None or age > max_age_ms]


def describe_stale(ages: dict[str, float | None], names: list[str], max_age_ms: float) -> str:
    """One line naming the stale values and their ages, e.g. for a refused start."""
    parts = []
    for name in names:
        age = ages[name]
        parts.append(f"{name} has no stamp" if age is None else f"{name} is {_seconds(age)} old")
    return f"{'; '.join(parts)} (limit {_seconds(max_age_ms)})"


def _seconds(ms: float) -> str:
    return f"{ms / 1000:.1f} s" if abs(ms) >= 1000 else f"{ms:.0f} ms"
