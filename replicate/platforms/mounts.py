"""Where the arm's camera is: on the tool (eye-in-hand, ``mount = "hand"``) or fixed in the
world, looking at the target the tool carries (eye-to-hand, ``mount = "world"``). Each
mount gives the true camera and target poses in the robot base frame f for a flange pose
fMe, the flange pose that shows the target at a relative pose, and the tool twist (in e)
that a camera velocity v_c commands through the placement the controller believes.

On the hand (vpServo's EYEINHAND_L_cVe_eJe): the camera moves with the tool, so the tool
twist of v_c is ``v_e = eVc_hat v_c``, with eMc_hat the believed mounting.

In the world (vpServo's EYETOHAND_L_cVe_eJe, EYETOHAND_L_cVf_fJe: ``J = -L cVe eJe``): the
camera is fixed at fMc and the target moves with the tool, at ``fMo = fMe eMo``. The image
depends only on the relative pose ``cMo = cMf fMo``. A camera moving with the twist v_c
(in c) changes it as ``cMo(t + dt) = exp(-[v_c] dt) cMo``; the target moving, instead, by
the spatial twist u_c (the motion of the body, expressed in c: v the velocity of the body's
point at c's origin) changes it as ``cMo(t + dt) = exp([u_c] dt) cMo``. The same image
motion, ``ds/dt = L v_c``, therefore asks the target for ``u_c = -v_c``: the sign of the
target's motion. The tool is rigid with the target, so it moves by the same rigid motion,
which in e (v the velocity of e's origin) is ``v_e = -eVc_hat v_c`` with
``eMc_hat = fMe^-1 fMc_hat``, the believed camera placement seen from the flange now:
``ds/dt = -L cVe eJe dq/dt`` is ViSP's eye-to-hand Jacobian. The camera c and the believed
one c^ are both fixed in f, so a placement error acts as on the hand: the true camera sees
the relative motion of a camera moving by ``cVc^ v_c`` (``cMc^ = fMc^-1 fMc_hat``).
"""

from __future__ import annotations

from typing import Protocol

from replicate.geometry import Array, inverse
from replicate.robots.base import twist_transform

MOUNTS = ("hand", "world")
"""The mounts by name (a cell's ``[hand_eye] mount``)."""


class Mount(Protocol):
    """The camera's mount: the true camera and target, and the tool twist of v_c."""

    carries_target: bool  # whether the tool carries the target (the camera is fixed)

    def fMc(self, fMe: Array) -> Array:
        """The true camera pose in f with the flange at fMe."""
        ...

    def fMo(self, fMe: Array) -> Array:
        """The true target pose in f with the flange at fMe."""
        ...

    def fMcd(self, fMe: Array) -> Array:
        """Where the camera would see the target as desired (c*Mo), with the flange at fMe."""
        ...

    def fMe_showing(self, cdMc: Array) -> Array:
        """The flange pose at which the camera is at c*Mc from the desired camera frame, the
        target at ``cMo = c*Mc^-1 c*Mo`` from it."""
        ...

    def tool_twist(self, fMe: Array, v_c: Array) -> Array:
        """The tool twist (in e) that v_c (in the believed camera frame) commands, the
        flange believed at fMe."""
        ...

    def frames(self, fMe: Array) -> dict[tuple[str, str], Array]:
        """The mount's frames for /tf: the camera, the target, the desired camera."""
        ...


class HandMount:
    """The camera on the tool at eMc (the controller believing eMc_hat); the target fixed
    at fMo."""

    carries_target = False

    def __init__(self, eMc: Array, eMc_hat: Array, fMo: Array, cdMo: Array) -> None:
        self.eMc, self._fMo = eMc, fMo
        self.eVc_hat = twist_transform(eMc_hat)
        self._fMcd = fMo @ inverse(cdMo)

    def fMc(self, fMe: Array) -> Array:
        return fMe @ self.eMc

    def fMo(self, fMe: Array) -> Array:
        return self._fMo

    def fMcd(self, fMe: Array) -> Array:
        return self._fMcd

    def fMe_showing(self, cdMc: Array) -> Array:
        return self._fMcd @ cdMc @ inverse(self.eMc)

    def tool_twist(self, fMe: Array, v_c: Array) -> Array:
        return self.eVc_hat @ v_c

    def frames(self, fMe: Array) -> dict[tuple[str, str], Array]:
        return {
            ("e", "camera"): self.eMc,
            ("base", "target"): self._fMo,
            ("base", "desired_camera"): self._fMcd,
        }


class WorldMount:
    """The camera fixed at fMc (the controller believing fMc_hat); the target on the tool at
    eMo (module docstring). The desired camera is the camera itself."""

    carries_target = True

    def __init__(self, fMc: Array, fMc_hat: Array, eMo: Array, cdMo: Array) -> None:
        self._fMc, self.fMc_hat, self.eMo, self.cdMo = fMc, fMc_hat, eMo, cdMo

    def fMc(self, fMe: Array) -> Array:
        return self._fMc

    def fMo(self, fMe: Array) -> Array:
        return fMe @ self.eMo

    def fMcd(self, fMe: Array) -> Array:
        return self.fMo(fMe) @ inverse(self.cdMo)

    def fMe_showing(self, cdMc: Array) -> Array:
        return self._fMc @ inverse(cdMc) @ self.cdMo @ inverse(self.eMo)

    def tool_twist(self, fMe: Array, v_c: Array) -> Array:
        return -twist_transform(inverse(fMe) @ self.fMc_hat) @ v_c

    def frames(self, fMe: Array) -> dict[tuple[str, str], Array]:
        return {
            ("base", "camera"): self._fMc,
            ("e", "target"): self.eMo,
            ("base", "desired_camera"): self._fMc,
            ("base", "desired_target"): self._fMc @ self.cdMo,
        }
