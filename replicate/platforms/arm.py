"""The camera on a simulated arm (a ``replicate.robots`` robot: the Viper 850, the Panda),
on its tool (eye-in-hand) or fixed in the world, looking at the target the tool carries
(eye-to-hand): the cell's mount, replicate.platforms.mounts.

A camera velocity v_c is turned into joint velocities through the camera placement the
controller *believes* (the hand-eye transform ``eMc_hat``, or the fixed camera's
``fMc_hat``) and the arm's Jacobian (as ViSP's vpRobotViper850 does for a velocity in the
camera frame; ``eJe(q)^-1 v_e`` for a 6-joint robot, a damped pseudo-inverse with a
null-space term for a redundant one):

    v_e = eVc_hat v_c (on the tool; -eVc_hat v_c in the world),
    dq/dt = robot.joint_velocities(q, v_e)

then either driven by pybullet's velocity motors, within the URDF's effort limits, with
physics stepping under gravity and the exact MLCP solver (``dynamic``; replicate.bullet says
why that solver) or
integrated exactly, ``q <- q + dq/dt dt`` (``kinematic``). The camera that sees the scene
sits at the *true* mounting, ``fMc = fMe(q) eMc`` (or fixed at fMc, the target at
``fMe(q) eMo``), with fMe read from pybullet's link state.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from replicate import foxglove
from replicate.bullet import connect, p, silenced
from replicate.config import ExperimentError
from replicate.delay import Delay
from replicate.geometry import Array, inverse, transform_points
from replicate.log import NUMBER_ARRAY, STEP
from replicate.platforms.actuation import actuation_for
from replicate.platforms.base import Observation, logs_image
from replicate.platforms.held_joints import held_joints, hold
from replicate.platforms.kinds import Built
from replicate.platforms.mounts import HandMount, Mount, WorldMount
from replicate.rendering import DISC_RADIUS, Renderer, load_target, renderer_for
from replicate.robots import robot_model
from replicate.sensing import ExactSensor, ImageSensor, LostFeature, Measurement, Sensor
from replicate.vision import DotTracker

if TYPE_CHECKING:
    from replicate.experiment import Experiment
    from replicate.platforms.arm_config import ArmConfig

CAMERA_PATH_POSES = 64
"""The most camera poses /camera_path holds (foxglove.Thinned)."""
JOINTS_SCHEMA = {
    "title": "replicate.Joints",
    "description": "Joint angles (rad) and velocities (rad/s) of the arm.",
    "type": "object",
    "properties": {
        **STEP,
        "q": NUMBER_ARRAY,
        "dq_commanded": NUMBER_ARRAY,
        "dq_measured": NUMBER_ARRAY,
    },
}
JOINTS_APPLIED_SCHEMA = {
    **JOINTS_SCHEMA,
    "properties": {**JOINTS_SCHEMA["properties"], "dq_applied": NUMBER_ARRAY},
}
"""/joints of an arm whose controller limits, ramps or lags (replicate.platforms.actuation)."""


def mount_of(config: ArmConfig, cdMo: Array) -> Mount:
    """The cell's mount: the camera on the tool, or fixed in the world."""
    if config.mount == "world":
        assert config.eMo is not None  # Cell.check
        return WorldMount(config.true_eMc.M, config.believed_eMc.M, config.eMo.M, cdMo)
    assert config.fMo is not None  # Cell.check
    return HandMount(config.true_eMc.M, config.believed_eMc.M, config.fMo.M, cdMo)


class Arm:
    """The arm in a pybullet DIRECT session, with the target fixed at ``fMo`` or carried by
    the tool; the world frame is the robot base frame f. The initial configuration is the
    inverse kinematics of the initial camera pose (of the target's, seen from a fixed
    camera, and that of the desired one too); a pose the arm cannot reach is an
    ExperimentError."""

    def __init__(self, exp: Experiment, renderer: Renderer) -> None:
        config: ArmConfig = exp.platform_config
        self.substeps = round(exp.control.dt / config.physics_dt)  # whole: ArmKind.check
        self.config, self.renderer, self.dt = config, renderer, exp.control.dt
        self.oP = exp.points
        self.mount = mount_of(config, exp.cdMo.M)
        self.model = robot_model(config.robot)
        self.joint_names = self.model.joint_names
        self.image_every = config.image_every
        q_seed = self.model.q_seed if config.q_seed is None else config.q_seed
        self.q0 = self._initial_configuration(exp.cdMc.M, q_seed, "initial")
        self.qd = (
            self._initial_configuration(np.eye(4), self.q0, "desired")
            if self.mount.carries_target
            else None
        )  # the desired view is shown by the arm where it carries the target
        self.client = connect(config.physics_dt, gravity=True)
        with silenced():  # a URDF's warnings (a link without inertia) on stdout
            self.robot = p.loadURDF(
                str(self.model.urdf_path), useFixedBase=True, physicsClientId=self.client
            )
        self.target = load_target(self.client, self.mount.fMo(self.model.fMe(self.q0)))
        self.joint_ids = list(self.model.joint_indices)
        hold(
            self.client,
            self.robot,
            held_joints(self.client, self.robot, self.model.joint_indices, self.model.ee_link),
        )
        self.efforts = [
            p.getJointInfo(self.robot, j, physicsClientId=self.client)[10] for j in self.joint_ids
        ]
        self._set_joints(self.q0)
        self.dq_commanded = np.zeros(len(self.joint_ids))
        self.delayed = Delay(config.command_delay_steps, self.dq_commanded)
        self.actuation = actuation_for(config, self.model.velocity_limits, self.dt)
        self.k = 0
        self._seen: Observation | None = None  # this period's observation, until apply()
        self.description = foxglove.robot_description(self.model.urdf_path)
        self.camera_path = foxglove.Thinned(CAMERA_PATH_POSES)
        self.desired_image: NDArray[np.uint8] | None = None  # observe_desired(): at step 0

    def _initial_configuration(self, cdMc: Array, q_seed: Array, what: str) -> Array:
        """The IK of the flange pose that puts the camera at c*Mc (``what``: which pose)."""
        try:
            return self.model.inverse_kinematics(self.mount.fMe_showing(cdMc), q_seed)
        except ValueError as exc:
            raise ExperimentError(
                f"{what} pose unreachable by the arm: {str(exc).split(': ', 1)[-1]}"
            ) from None

    def _set_joints(self, q: Array) -> None:
        for j, q_j in zip(self.joint_ids, q, strict=True):
            p.resetJointState(self.robot, j, q_j, 0.0, physicsClientId=self.client)

    def joints(self) -> tuple[Array, Array]:
        """Measured joint angles (rad) and velocities (rad/s)."""
        states = p.getJointStates(self.robot, self.joint_ids, physicsClientId=self.client)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def fMe(self) -> Array:
        """The end-effector pose as pybullet's simulated arm has it."""
        state = p.getLinkState(
            self.robot,
            self.model.ee_link,
            computeForwardKinematics=True,
            physicsClientId=self.client,
        )
        M = np.eye(4)
        M[:3, :3] = Rotation.from_quat(state[5]).as_matrix()
        M[:3, 3] = state[4]
        return M

    def _at(self, fMe: Array, telemetry: dict[str, Any], dots_only: bool = False) -> Observation:
        """What the camera sees with the flange at fMe."""
        fMc, fMo, fMcd = self.mount.fMc(fMe), self.mount.fMo(fMe), self.mount.fMcd(fMe)
        return self._observation(fMc, fMo, fMcd, telemetry, dots_only)

    def _observation(
        self,
        fMc: Array,
        fMo: Array,
        fMcd: Array,
        telemetry: dict[str, Any],
        dots_only: bool = False,
    ) -> Observation:
        """What the camera at fMc sees of the target at fMo (moved there where the tool
        carries it), with the desired camera at fMcd."""
        if self.mount.carries_target:
            quaternion = Rotation.from_matrix(fMo[:3, :3]).as_quat().tolist()
            p.resetBasePositionAndOrientation(
                self.target, fMo[:3, 3].tolist(), quaternion, physicsClientId=self.client
            )
        return Observation(
            cdMc=inverse(fMcd) @ fMc,
            cP=transform_points(inverse(fMc) @ fMo, self.oP),
            image=self.renderer.render(self.client, fMc, dots_only=dots_only),
            telemetry=telemetry,
        )

    def observe(self) -> Observation:
        """The scene now, rendered once a control period: until ``apply`` moves the arm,
        observe() returns the same observation (the start-up check's initial image is the
        loop's first)."""
        if self._seen is None:
            self._seen = self._observe()
        return self._seen

    def _observe(self) -> Observation:
        q, dq = self.joints()
        fMe = self.fMe()
        telemetry = self._telemetry(self.k * self.dt, q, dq, fMe)
        # an image that is not logged is drawn only where the dot detector reads it
        obs = self._at(fMe, telemetry, not logs_image(self.image_every, self.k))
        obs.stop = self._joint_limit(q)
        return obs

    def _telemetry(self, t: float, q: Array, dq: Array, fMe: Array) -> dict[str, Any]:
        """The arm's channels at step k: /joints, /joint_states (what Foxglove's URDF layer
        reads), /tf (with the URDF's root link on base, where the layer hangs the model),
        /camera_path (the true camera's poses so far) and, at step 0, /robot_description
        and /desired_image (the image from the desired pose, where images are logged)."""
        self.camera_path.add(self.k, self.mount.fMc(fMe))
        transforms = {("world", "base"): np.eye(4), ("base", "e"): fMe, **self.mount.frames(fMe)}
        transforms["base", self.description[1]] = np.eye(4)
        joints = {
            "t": t,
            "k": self.k,
            "q": q.tolist(),
            "dq_commanded": self.dq_commanded.tolist(),
            "dq_measured": dq.tolist(),
        }
        if self.actuation.acts:
            joints["dq_applied"] = self.actuation.dq.tolist()
        telemetry: dict[str, Any] = {
            "/joints": (
                JOINTS_APPLIED_SCHEMA if self.actuation.acts else JOINTS_SCHEMA,
                joints,
            ),
            "/joint_states": (
                foxglove.JOINT_STATES,
                foxglove.joint_states(t, self.joint_names, q, dq),
            ),
            "/tf": (foxglove.FRAME_TRANSFORMS, foxglove.frame_transforms(t, transforms)),
            "/camera_path": (
                foxglove.POSES_IN_FRAME,
                foxglove.poses_in_frame(t, "base", self.camera_path.items()),
            ),
        }
        if self.k == 0:
            telemetry["/robot_description"] = (foxglove.STRING, {"data": self.description[0]})
        if self.k == 0 and self.image_every and self.desired_image is not None:
            telemetry["/desired_image"] = (
                foxglove.COMPRESSED_IMAGE,
                foxglove.compressed_image(t, "desired_camera", self.desired_image),
            )
        return telemetry

    def _joint_limit(self, q: Array) -> tuple[str, str] | None:
        """("joint_limit", reason) when a joint is within arm.joint_margin_deg of a limit."""
        limits = self.model.joint_limits
        margin = np.degrees(np.minimum(q - limits[:, 0], limits[:, 1] - q))
        near = np.flatnonzero(margin < self.config.joint_margin_deg)
        if not len(near):
            return None
        joints = ", ".join(
            f"{j + 1} at {np.degrees(q[j]):.1f} deg ({margin[j]:.2f} deg from its limit)"
            for j in near
        )
        return "joint_limit", f"joint {joints} < {self.config.joint_margin_deg:g} deg"

    def observe_desired(self) -> Observation:
        """The view from the desired pose (teach by showing), rendered without moving the arm
        (the camera put at fMcd), or, where the tool carries the target, with the arm shown
        at the desired configuration and put back; its image is logged once, on
        /desired_image at step 0."""
        if self.qd is None:
            fMcd, fMo = self.mount.fMcd(self.fMe()), self.mount.fMo(self.fMe())
            obs = self._observation(fMcd, fMo, fMcd, {})
        else:
            self._set_joints(self.qd)
            obs = self._at(self.fMe(), {})
            self._set_joints(self.q0)
        self.desired_image = obs.image
        return obs

    def joint_velocities(self, v_c: Array) -> Array:
        """dq/dt for the tool twist of v_c through the believed placement, the flange where
        the robot's kinematics put it (the robot resolves it)."""
        q, _ = self.joints()
        return self.model.joint_velocities(q, self.mount.tool_twist(self.model.fMe(q), v_c))

    def apply(self, v_c: Array) -> None:
        """Drive the joints for one control period with the joint velocities of v_c, or, with
        arm.command_delay_steps = d, with those commanded d periods ago (zero before), as the
        arm's controller applies them (replicate.platforms.actuation); the commanded ones
        are logged (/joints dq_commanded), and the applied ones where it acts (dq_applied)."""
        self.dq_commanded = self.joint_velocities(v_c)
        dq = self.actuation(self.delayed(self.dq_commanded))
        self._seen = None
        if self.config.mode == "kinematic":
            q, _ = self.joints()
            for j, q_j, dq_j in zip(self.joint_ids, q + dq * self.dt, dq, strict=True):
                p.resetJointState(self.robot, j, q_j, dq_j, physicsClientId=self.client)
        else:
            p.setJointMotorControlArray(
                self.robot, self.joint_ids, p.VELOCITY_CONTROL,
                targetVelocities=dq.tolist(), forces=self.efforts, physicsClientId=self.client,
            )  # fmt: skip
            for _ in range(self.substeps):
                p.stepSimulation(physicsClientId=self.client)
        self.k += 1

    def close(self) -> None:
        if p.isConnected(self.client):
            p.disconnect(self.client)


def _initial_truth(exp: Experiment) -> Observation:
    """The points seen from the initial pose, from the experiment alone."""
    cMo = inverse(exp.cdMc.M) @ exp.cdMo.M
    return Observation(cdMc=exp.cdMc.M, cP=transform_points(cMo, exp.points))


def _measured(sensor: Sensor, obs: Observation, what: str) -> Measurement:
    try:
        return sensor.measure(obs)
    except LostFeature as exc:
        raise ExperimentError(f"{what}: {exc}; choose a pose that shows every point") from None


def build(exp: Experiment) -> Built:
    """The arm, its image sensor, and the desired measurement from the desired image; the
    initial and desired images are checked before the run, as one would on the real robot."""
    try:  # the initial image must show every point
        ExactSensor(exp.camera, require_in_image=True).measure(_initial_truth(exp))
    except LostFeature as exc:
        raise ExperimentError(
            f"initial pose: {exc} of the initial image; choose a pose that sees all points"
        ) from None
    config: ArmConfig = exp.platform_config
    try:
        renderer = renderer_for(exp.camera, config.supersampling, config.renderer)
    except RuntimeError as exc:  # renderer "gl" forced where OpenGL cannot start
        raise ExperimentError(f"vision.renderer: {exc}; or choose renderer auto or tiny") from None
    platform = Arm(exp, renderer)

    def sensor_from(obs: Observation) -> ImageSensor:
        expected = exp.camera.project(obs.cP)  # the user's initial click
        return ImageSensor(
            exp.camera, DotTracker(expected, config.gate_px, config.max_missing_frames),
            config.min_area_px, config.max_area_px, exp.believed_camera,
        )  # fmt: skip

    try:
        desired = platform.observe_desired()
        desired_measurement = _measured(sensor_from(desired), desired, "desired image")
        sensor = sensor_from(_initial_truth(exp))
        _measured(sensor, platform.observe(), "initial image")
    except ExperimentError:
        platform.close()
        raise
    return Built(platform, sensor, desired_measurement, DISC_RADIUS)
