"""The eye-in-hand camera on a simulated arm (a ``replicate.robots`` robot: the Viper 850, the
Panda).

A camera velocity v_c is turned into joint velocities through the hand-eye transform the
controller *believes*, ``eMc_hat``, and the arm's Jacobian (as ViSP's vpRobotViper850 does
for a velocity in the camera frame; ``eJe(q)^-1 v_e`` for a 6-joint robot, a damped
pseudo-inverse with a null-space term for a redundant one):

    v_e = eVc_hat v_c,    dq/dt = robot.joint_velocities(q, v_e)

then either driven by pybullet's velocity motors, within the URDF's effort limits, with
physics stepping under gravity and the exact MLCP solver (``dynamic``; replicate.bullet says
why that solver) or
integrated exactly, ``q <- q + dq/dt dt`` (``kinematic``). The camera that sees the scene
sits at the *true* mounting, ``fMc = fMe(q) eMc``, with fMe read from pybullet's link state.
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
from replicate.platforms.kinds import Built
from replicate.rendering import DISC_RADIUS, Renderer, load_target, renderer_for
from replicate.robots import robot_model
from replicate.robots.base import twist_transform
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


class Arm:
    """The arm in a pybullet DIRECT session, with the target fixed at ``fMo``; the world
    frame is the robot base frame f. The initial configuration is the inverse kinematics of
    the initial camera pose; a pose the arm cannot reach is an ExperimentError."""

    def __init__(self, exp: Experiment, renderer: Renderer) -> None:
        config: ArmConfig = exp.platform_config
        self.substeps = round(exp.control.dt / config.physics_dt)  # whole: ArmKind.check
        self.config, self.renderer, self.dt = config, renderer, exp.control.dt
        self.oP = exp.points
        self.fMo = config.fMo.M
        self.fMcd = self.fMo @ inverse(exp.cdMo.M)
        self.eMc = config.true_eMc.M
        self.eVc_hat = twist_transform(config.believed_eMc.M)
        self.model = robot_model(config.robot)
        self.joint_names = self.model.joint_names
        self.image_every = config.image_every
        q_seed = self.model.q_seed if config.q_seed is None else config.q_seed
        self.q0 = self._initial_configuration(self.fMcd @ exp.cdMc.M, q_seed)
        self.client = connect(config.physics_dt, gravity=True)
        with silenced():  # a URDF's warnings (a link without inertia) on stdout
            self.robot = p.loadURDF(
                str(self.model.urdf_path), useFixedBase=True, physicsClientId=self.client
            )
        load_target(self.client, self.fMo)
        self.joint_ids = list(self.model.joint_indices)
        self.efforts = [
            p.getJointInfo(self.robot, j, physicsClientId=self.client)[10] for j in self.joint_ids
        ]
        for j, q_j in zip(self.joint_ids, self.q0, strict=True):
            p.resetJointState(self.robot, j, q_j, 0.0, physicsClientId=self.client)
        self.dq_commanded = np.zeros(len(self.joint_ids))
        self.delayed = Delay(config.command_delay_steps, self.dq_commanded)
        self.actuation = actuation_for(config, self.model.velocity_limits, self.dt)
        self.k = 0
        self._seen: Observation | None = None  # this period's observation, until apply()
        self.description = foxglove.robot_description(self.model.urdf_path)
        self.camera_path = foxglove.Thinned(CAMERA_PATH_POSES)
        self.desired_image: NDArray[np.uint8] | None = None  # observe_desired(): at step 0

    def _initial_configuration(self, fMc: Array, q_seed: Array) -> Array:
        try:
            return self.model.inverse_kinematics(fMc @ inverse(self.eMc), q_seed)
        except ValueError as exc:
            raise ExperimentError(
                f"initial pose unreachable by the arm: {str(exc).split(': ', 1)[-1]}"
            ) from None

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

    def _observation(
        self, fMc: Array, telemetry: dict[str, Any], dots_only: bool = False
    ) -> Observation:
        return Observation(
            cdMc=inverse(self.fMcd) @ fMc,
            cP=transform_points(inverse(fMc) @ self.fMo, self.oP),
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
        fMc = fMe @ self.eMc
        telemetry = self._telemetry(self.k * self.dt, q, dq, fMe)
        # an image that is not logged is drawn only where the dot detector reads it
        obs = self._observation(fMc, telemetry, not logs_image(self.image_every, self.k))
        obs.stop = self._joint_limit(q)
        return obs

    def _telemetry(self, t: float, q: Array, dq: Array, fMe: Array) -> dict[str, Any]:
        """The arm's channels at step k: /joints, /joint_states (what Foxglove's URDF layer
        reads), /tf (with the URDF's root link on base, where the layer hangs the model),
        /camera_path (the true camera's poses so far) and, at step 0, /robot_description
        and /desired_image (the image from the desired pose, where images are logged)."""
        fMc = fMe @ self.eMc
        self.camera_path.add(self.k, fMc)
        transforms = {
            ("world", "base"): np.eye(4),
            ("base", "e"): fMe,
            ("e", "camera"): self.eMc,
            ("base", "target"): self.fMo,
            ("base", "desired_camera"): self.fMcd,
        }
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
        """The view from the desired pose (teach by showing), rendered without moving the arm;
        its image is logged once, on /desired_image at step 0."""
        obs = self._observation(self.fMcd, {})
        self.desired_image = obs.image
        return obs

    def joint_velocities(self, v_c: Array) -> Array:
        """dq/dt for the end-effector twist eVc_hat v_c (the robot resolves it)."""
        q, _ = self.joints()
        return self.model.joint_velocities(q, self.eVc_hat @ v_c)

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
