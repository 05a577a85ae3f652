"""The simulated DAISS system: scene, control path, ultrasound, phase tracker and planner.

One `DaissSimulation` is what both the gym env and the Robot's ``sim`` backend drive:

* `reset(seed)` starts an episode (phantom, lesion, layout, lighting and the
  pre-operative target estimate all drawn from the seed);
* `apply_action(action)` takes the 14-D tool-tip targets (each arm's base frame) at the
  policy rate, passes them through the control core (`DualArmCommandPipeline`: workspace
  clamp, `TargetQueue`, `CollisionGate`) and runs the Cartesian controller and the physics
  for one policy period;
* `observe()` renders the cameras and the ultrasound image, updates the phase tracker and
  the needle planner from those observations only, and returns images + state vector.
  With `blank_ultrasound` set, the B-mode image is all zeros before anything reads it (the
  image-ablation experiment): the monitor then sees no contact, so the phase stays
  PROBE_POSITIONING and the plan stays at the pre-operative prior.

Ground truth (needle tip vs. lesion) is used only for scoring, in `score()`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.control import DualArmCommandPipeline
from lerobot_daiss.geometry import Pose, check_rigid_transform, quaternion
from lerobot_daiss.perception import UltrasoundFeatures
from lerobot_daiss.phases import Phase
from lerobot_daiss.planning import NeedlePlan
from lerobot_daiss.procedure_monitor import ProcedureMonitor
from lerobot_daiss.sim.cartesian_controller import CartesianController
from lerobot_daiss.sim.config_simulation import SimulationConfig, check_seed
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.sim.scene import CAMERA_NAMES, DaissScene
from lerobot_daiss.sim.ultrasound import UltrasoundSimulator

HOLD_ACTION = np.full(len(features.action_names()), np.nan)
"""No new targets: `DaissSimulation.apply_action` rejects it and the arms keep heading to,
then hold, their last accepted targets, with the collision gate still running."""


@dataclass(frozen=True)
class Observation:
    """One frame: images ``uint8 (H, W, 3)`` by camera name and the state vector."""

    images: dict[str, np.ndarray]
    state: np.ndarray
    phase: Phase
    plan: NeedlePlan
    ultrasound: UltrasoundFeatures


class DaissSimulation:
    """The whole simulated system, one policy period per `apply_action`."""

    def __init__(self, config: SimulationConfig | None = None):
        self.config = config or SimulationConfig()
        c = self.config
        self.scene = DaissScene()
        self.controller = CartesianController(self.scene, c.control_rate_hz)
        self.fr3_T_panda = self.scene.fr3_T_panda()
        """Base-to-base transform the control path and the monitor use: the scene's true
        one unless `use_calibration` set a measured one."""
        self._calibrated_fr3_T_panda: np.ndarray | None = None
        model = self.scene.model
        self._arm_of_geom = [
            model.body(int(model.geom_bodyid[g])).name.split("/")[0] for g in range(model.ngeom)
        ]
        self.phantom = PhantomSpec()
        self.ultrasound: UltrasoundSimulator | None = None
        self.pipeline: DualArmCommandPipeline | None = None
        self.monitor: ProcedureMonitor | None = None
        """Phase tracker and planner; made at the first reset (it needs the image size)."""
        self.time_s = 0.0
        self.collisions = 0
        """Policy steps of this episode that ended with the two arms in physical contact."""
        self.blank_ultrasound = False
        """Zero the B-mode image at its source: the policy, the phase tracker and the
        planner all see a blank image (ablation)."""

    # -- episode ------------------------------------------------------------------------

    def reset(self, seed: int) -> Observation:
        """Start an episode from ``seed``; returns the first observation."""
        seed = check_seed(seed)
        c = self.config
        rng = np.random.default_rng(seed)
        self.phantom = PhantomSpec.sample(rng)
        self.scene.reset(seed)
        self.controller.reset()
        if self._calibrated_fr3_T_panda is None:
            self.fr3_T_panda = self.scene.fr3_T_panda()
        else:
            self.fr3_T_panda = self._calibrated_fr3_T_panda
        self.ultrasound = UltrasoundSimulator(
            self.phantom, c.ultrasound_height, c.ultrasound_width, seed=seed
        )
        world_T_phantom = self.scene.world_T_phantom()
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        prior_phantom = self.phantom.target_centre + rng.uniform(*c.prior_error_m) * direction
        prior = world_T_phantom[:3, :3] @ prior_phantom + world_T_phantom[:3, 3]
        if self.monitor is None:
            self.monitor = ProcedureMonitor(self.ultrasound.geometry, c.monitor)
        self.monitor.reset(prior, float(world_T_phantom[2, 3]), self.fr3_T_panda)
        probe, needle = self.measured_tool_poses()
        self.pipeline = self._make_pipeline(probe, needle)
        self.time_s = 0.0
        self.collisions = 0
        return self.observe()

    def use_calibration(self, fr3_T_panda: np.ndarray | None) -> None:
        """From the next `reset` on, gate and observe with a calibrated ``fr3_T_panda``
        (4×4) instead of the scene's true transform; None goes back to the truth."""
        if fr3_T_panda is not None:
            fr3_T_panda = check_rigid_transform(fr3_T_panda, "fr3_T_panda")
        self._calibrated_fr3_T_panda = fr3_T_panda

    def _make_pipeline(self, probe: Pose, needle: Pose) -> DualArmCommandPipeline:
        c = self.config
        return c.command_path.build(
            probe, needle, self.fr3_T_panda, c.control_rate_hz, c.policy_rate_hz
        )

    # -- acting -------------------------------------------------------------------------

    def apply_action(self, action) -> bool:
        """Run one policy period towards the 14-D tool-tip targets.

        A wrong shape raises ValueError. A NaN/inf value or a zero quaternion is rejected
        (returns False): the arms keep heading to, then hold, their last accepted targets.
        """
        action = np.asarray(action, dtype=float)
        n = len(features.action_names())
        if action.shape != (n,):
            raise ValueError(f"action must have shape ({n},), got {action.shape}")
        try:
            self.pipeline.submit(
                Pose.from_vector(action[:7], "probe action"),
                Pose.from_vector(action[7:], "needle action"),
            )
            accepted = True
        except ValueError:
            accepted = False
        for _ in range(self.config.ticks_per_step):
            result = self.pipeline.tick(*self.measured_tool_poses())  # gate sweeps the lag
            self.controller.step({"probe": result.probe, "needle": result.needle})
        self.collisions += self.scene_arm_contacts() > 0
        self.time_s += 1.0 / self.config.policy_rate_hz
        return accepted

    def scene_arm_contacts(self) -> int:
        """Physical contacts between the two arms (and their tools) right now."""
        count = 0
        for i in range(self.scene.data.ncon):
            contact = self.scene.data.contact[i]
            pair = (self._arm_of_geom[contact.geom1], self._arm_of_geom[contact.geom2])
            count += pair in (("fr3", "panda"), ("panda", "fr3"))
        return count

    # -- observing ----------------------------------------------------------------------

    def measured_tool_poses(self) -> tuple[Pose, Pose]:
        """Measured tool-tip poses, each in its arm's base frame."""
        return (
            Pose(*self.scene.tool_pose("probe", "base")),
            Pose(*self.scene.tool_pose("needle", "base")),
        )

    def needle_in_fr3(self, needle: Pose) -> Pose:
        """A needle pose in the Panda base frame expressed in the FR3 base frame, through
        the base-to-base transform (in sim the calibration is exact)."""
        return self.monitor.needle_in_fr3(needle)

    def render_ultrasound(self) -> np.ndarray:
        """B-mode image ``uint8 (H, W)`` under the probe, dark without contact."""
        probe_p, probe_q = self.scene.tool_pose("probe", "phantom")
        tip_p, tip_q = self.scene.tool_pose("needle", "phantom")
        axis = quaternion.to_matrix(tip_q)[:, 2]
        needle = (tip_p, tip_p - 0.12 * axis)
        coupled = self.scene.probe_contact_force() >= self.config.contact_force_n
        return self.ultrasound.render(quaternion.to_matrix(probe_q), probe_p, coupled, needle)

    def observe(self) -> Observation:
        c = self.config
        images = {
            name: self.scene.render(name, c.camera_height, c.camera_width) for name in CAMERA_NAMES
        }
        if self.blank_ultrasound:
            b_mode = np.zeros(self.ultrasound.geometry.shape, np.uint8)
        else:
            b_mode = self.render_ultrasound()
        images["ultrasound"] = np.repeat(b_mode[:, :, None], 3, axis=2)
        probe, needle = self.measured_tool_poses()
        state, phase, plan, us = self.monitor.update(
            b_mode,
            probe,
            needle,
            self.scene.joint_positions("probe"),
            self.scene.joint_positions("needle"),
            1.0 / c.policy_rate_hz,
        )
        return Observation(images, state, phase, plan, us)

    # -- scoring (ground truth) -----------------------------------------------------------

    def tip_to_target(self) -> float:
        """Distance (m) from the needle tip to the lesion centre (ground truth)."""
        tip, _ = self.scene.tool_pose("needle", "phantom")
        return float(np.linalg.norm(tip - self.phantom.target_centre))

    def tip_in_target(self) -> bool:
        return self.tip_to_target() <= self.phantom.lesion.radius

    def target_world(self) -> np.ndarray:
        """Lesion centre in the world (= FR3 base) frame (ground truth, for scoring)."""
        t = self.scene.world_T_phantom() @ np.append(self.phantom.target_centre, 1.0)
        return t[:3]
