"""The scripted operator with a trigger finger and a hand input device.

`FingerOperator` is the task framework's ScriptedOperator (humdex.tasks.operator) with two
additions the Scan&Pack and hand-retargeting tasks need:

- the index finger moves on its own: a task gives, per phase name, the index finger's flex
  target (0 straight, 1 fully curled), reached along the phase with the same minimum-jerk time
  scaling as the wrist; phases it does not name keep the index where it is (with the other
  fingers until a phase first names it);
- the keypoints pass through a hand input error model (humdex.mocap.hand_input_models: glove
  or vision tracking) before they leave the operator, one channel per hand. The vision model's
  occlusion test needs the headset's viewpoint of each hand: the operator's hand relative to its
  head mirrors the robot hand relative to the robot's head camera, so the eye is the head camera
  (on the torso link) in the robot palm frame, and a held object is an occluding sphere there.
  A lost frame is left out of the hand sample: the robot hand then holds its last command.
"""

from __future__ import annotations

import numpy as np

from humdex.frames import HandKeypoints
from humdex.mocap.hand_input_models import HandView
from humdex.mocap.synthetic import _THUMB_CLOSED, _THUMB_OPEN, _finger
from humdex.tasks.operator import SIDES, ScriptedOperator, min_jerk

#: Head camera on the torso link (humdex.robots.g1_model.HEAD_CAMERA_POS).
_HEAD_ON_TORSO = np.array([0.0576, 0.0175, 0.4299])


def finger_points(grasp: float, index: float | None, side: str) -> np.ndarray:
    """(21, 3) MediaPipe keypoints: all fingers closed by `grasp`, the index by `index` if given."""
    fingers = {}
    for name in ("index", "middle", "ring", "little"):
        g = index if (name == "index" and index is not None) else grasp
        fingers[name] = _finger(name, (g * 1.2, g * 1.5, g * 1.0))
    thumb = (1 - grasp) * _THUMB_OPEN + grasp * _THUMB_CLOSED
    points = np.vstack(
        [
            np.zeros((1, 3)),
            thumb,
            fingers["index"],
            fingers["middle"],
            fingers["ring"],
            fingers["little"],
        ]
    )
    return points * np.array([1.0, -1.0, 1.0]) if side == "left" else points


class FingerOperator(ScriptedOperator):
    """ScriptedOperator + an independent index finger + a hand input model (module docstring).

    `index_plan`: phase name -> {side: index flex target}; `hand_input`: an error model with
    `channel(side, rng)` (None: clean keypoints); `occluders()`: {side: [(world centre, radius)]}
    of held objects, read each frame.
    """

    def __init__(
        self,
        phases,
        eyes,
        rng,
        index_plan: dict | None = None,
        hand_input=None,
        occluders=None,
        **kw,
    ) -> None:
        super().__init__(phases, eyes, rng, **kw)
        self.index_plan = index_plan or {}
        self.index: dict[str, float | None] = dict.fromkeys(SIDES, None)
        self._index_start: dict[str, float | None] = dict(self.index)
        self._index_phase = -2
        self.eyes = eyes
        self.occluders = occluders or (dict)
        input_rng = np.random.default_rng(rng.integers(1 << 62))
        self.channels = (
            {s: hand_input.channel(s, input_rng) for s in SIDES} if hand_input is not None else None
        )

    def _update_index(self, t: float) -> None:
        if self._phase_index != self._index_phase:
            self._index_phase = self._phase_index
            self._index_start = {
                s: (self.index[s] if self.index[s] is not None else self.grasp[s]) for s in SIDES
            }
        if not self._locked or self.done or self._phase_index < 0:
            return
        phase = self.phases[self._phase_index]
        plan = self.index_plan.get(phase.name)
        if plan is None:
            return  # phases the plan does not name keep the index where it is
        s = min_jerk((t - self._phase_start) / phase.duration)
        for side, target in plan.items():
            start = self._index_start[side]
            self.index[side] = float(start + s * (target - start))

    def step(self, t: float):
        frame, _ = super().step(t)
        self._update_index(t)
        return frame, self.observed_hands(t)

    def hands(self, t: float) -> dict[str, HandKeypoints]:
        """The operator's true hand keypoints."""
        return {
            s: HandKeypoints(t, s, "mediapipe21", finger_points(self.grasp[s], self.index[s], s))
            for s in SIDES
        }

    def observed_hands(self, t: float) -> dict[str, HandKeypoints]:
        """The keypoints as the input device reports them (a lost hand is left out)."""
        true = self.hands(t)
        if self.channels is None:
            return true
        out = {}
        for s, kp in true.items():
            points = self.channels[s](kp.points, t, self.view(s))
            if points is not None:
                out[s] = HandKeypoints(t, s, "mediapipe21", points)
        return out

    def view(self, side: str) -> HandView:
        """The headset's view of one hand, in the hand's wrist (= robot palm) frame."""
        model, data = self.eyes.model, self.eyes.data
        palm = self.eyes.palm[side]
        rot = data.xmat[palm].reshape(3, 3)
        origin = data.xpos[palm]
        torso = model.body("torso_link").id
        eye = data.xpos[torso] + data.xmat[torso].reshape(3, 3) @ _HEAD_ON_TORSO
        occ = tuple(((np.asarray(c) - origin) @ rot, r) for c, r in self.occluders().get(side, ()))
        return HandView((eye - origin) @ rot, occ)
