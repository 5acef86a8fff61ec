"""A scripted expert that solves FrankaKitchen-v1 tasks through ``env.step`` alone.

Each task is a short list of Cartesian waypoints for the grip point (the middle of the
finger pads), placed relative to the task's site when the task begins. A damped
least-squares differential IK on the hand turns the waypoint into a joint target, and
the target into the env's action: FrankaKitchen sets each position servo to
``last_noisy_qpos + clip(2 * action) * dt``, so the action is the joint step divided by
``2 * dt``. The expert reads the sim to plan and to measure where the hand is; it never
writes the state.

Randomness (approach distances, jitter, speeds, pauses, how far a door or knob is
pushed, optionally the task order) comes from the ``rng`` given per episode, so that
episodes differ while the expert stays reliable.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import OBS_ELEMENT_GOALS

from src.kitchen.tasks import validate_tasks

SOLVABLE_TASKS: tuple[str, ...] = (
    "kettle",
    "microwave",
    "light switch",
    "slide cabinet",
    "bottom burner",
)

# The hand horizontal, approaching along +y (into the kitchen), fingers closing along x:
# the reset pose, squared up. Columns are the end-effector site's axes in the world.
FACING_KITCHEN = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
# The finger pads' middle lies this far beyond the end_effector site along its z-axis;
# the pads reach about 0.03 m either side of it.
GRIP_OFFSET = 0.016
OPEN, CLOSED = 1.0, -1.0

ARM = slice(0, 7)
IK_GAIN = 2.0  # the damped servo covers about half a commanded step per env step
IK_DAMPING = 0.05
NULLSPACE_GAIN = 0.05
LIMIT_MARGIN = 0.1  # rad kept from each joint limit
MAX_ROTATION_STEP = 0.1  # rad per env step
TRANSIT_TURN_TOLERANCE = 0.2  # rad: on the way between tasks the hand may still be turning


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rotation_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking ``current`` to ``target``."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, (target @ current.T).ravel())
    rotvec = np.zeros(3)
    mujoco.mju_quat2Vel(rotvec, quat, 1.0)
    return rotvec


def _clip_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = np.linalg.norm(vector)
    return vector * (limit / norm) if norm > limit else vector


@dataclass(frozen=True)
class Waypoint:
    """Where the grip point should go, how the hand is turned, and the gripper command.

    ``speed`` is the largest Cartesian step per env step (m); the waypoint is passed once
    within ``tolerance`` (m) and ``turn_tolerance`` (rad) and held for ``pause`` steps,
    or given up after ``max_steps``, so a blocked motion cannot stall the episode.
    With ``joints`` set, the arm moves to those joint angles instead (``speed`` and
    ``tolerance`` then in rad) and the pose is ignored.
    """

    position: np.ndarray
    rotation: np.ndarray
    gripper: float
    speed: float
    tolerance: float = 0.01
    turn_tolerance: float = 0.05
    pause: int = 0
    max_steps: int = 40
    joints: np.ndarray | None = None


class _ArmController:
    """Joint-velocity actions that move the grip point towards a waypoint."""

    def __init__(self, env: gym.Env):
        kitchen = env.unwrapped
        self._robot = kitchen.robot_env
        self.model, self.data = kitchen.model, kitchen.data
        self._site = self.model.site("end_effector").id
        self._body = int(self.model.site_bodyid[self._site])
        self._kp = self.model.actuator_gainprm[: self.model.nu, 0].copy()
        self._low = self.model.jnt_range[ARM, 0] + LIMIT_MARGIN
        self._high = self.model.jnt_range[ARM, 1] - LIMIT_MARGIN
        self._middle = self.model.jnt_range[ARM].mean(axis=1)
        self._jacp = np.zeros((3, self.model.nv))
        self._jacr = np.zeros((3, self.model.nv))

    def grip_pose(self) -> tuple[np.ndarray, np.ndarray]:
        rotation = self.data.site_xmat[self._site].reshape(3, 3).copy()
        position = self.data.site_xpos[self._site] + GRIP_OFFSET * rotation[:, 2]
        return position, rotation

    def errors(self, waypoint: Waypoint) -> tuple[float, float]:
        if waypoint.joints is not None:
            return float(np.abs(waypoint.joints - self.data.qpos[ARM]).max()), 0.0
        position, rotation = self.grip_pose()
        return (
            float(np.linalg.norm(waypoint.position - position)),
            float(np.linalg.norm(_rotation_error(waypoint.rotation, rotation))),
        )

    def action(self, waypoint: Waypoint) -> np.ndarray:
        qpos = self.data.qpos[ARM].copy()
        if waypoint.joints is not None:
            step = np.clip(waypoint.joints - qpos, -waypoint.speed, waypoint.speed) / IK_GAIN
        else:
            position, rotation = self.grip_pose()
            error = np.concatenate(
                [
                    _clip_norm(waypoint.position - position, waypoint.speed),
                    _clip_norm(_rotation_error(waypoint.rotation, rotation), MAX_ROTATION_STEP),
                ]
            )
            mujoco.mj_jac(self.model, self.data, self._jacp, self._jacr, position, self._body)
            jacobian = np.vstack([self._jacp[:, ARM], self._jacr[:, ARM]])
            step = self._joint_step(jacobian, error, qpos)
        # Without the gravity term the servos sag and the hand stalls short of the target.
        target = qpos + IK_GAIN * step + self.data.qfrc_bias[ARM] / self._kp[ARM]
        action = np.empty(self.model.nu)
        action[ARM] = (target - self._robot._last_robot_qpos[ARM]) / (2.0 * self._robot.dt)
        action[7:] = waypoint.gripper
        return np.clip(action, -1.0, 1.0)

    def _joint_step(self, jacobian: np.ndarray, error: np.ndarray, qpos: np.ndarray) -> np.ndarray:
        """Damped least squares, dropping joints that would run into a limit, with a weak
        pull towards mid-range in the null space (the reset pose starts at joint 2's
        limit, and a free redundant joint drifts)."""
        active = np.ones(qpos.size, dtype=bool)
        towards_middle = NULLSPACE_GAIN * (self._middle - qpos)
        for _ in range(qpos.size):
            masked = jacobian * active
            pinv = masked.T @ np.linalg.inv(masked @ masked.T + IK_DAMPING**2 * np.eye(6))
            nullspace = np.eye(qpos.size) - pinv @ masked
            step = pinv @ error + nullspace @ (towards_middle * active)
            reached = qpos + IK_GAIN * step
            blocked = ((reached < self._low) & (step < 0)) | ((reached > self._high) & (step > 0))
            if not (blocked & active).any():
                break
            active &= ~blocked
        return step * active


@dataclass
class _Style:
    """One episode's draw of the expert's free choices."""

    speed: float
    approach: float
    pause_probability: float

    @classmethod
    def draw(cls, rng: np.random.Generator) -> _Style:
        return cls(
            speed=float(rng.uniform(0.75, 1.25)),
            approach=float(rng.uniform(0.10, 0.16)),
            pause_probability=float(rng.uniform(0.0, 0.4)),
        )


def validate_solvable(tasks: Sequence[str]) -> list[str]:
    """The tasks as a list, if they are kitchen tasks the scripted expert solves."""
    tasks = validate_tasks(tasks)
    unsolvable = [t for t in tasks if t not in SOLVABLE_TASKS]
    if unsolvable:
        raise ValueError(
            f"the scripted expert cannot solve {unsolvable}; it solves {list(SOLVABLE_TASKS)}"
        )
    return tasks


class KitchenExpert:
    """Solves ``tasks`` one after another in FrankaKitchen-v1.

    Call :meth:`reset` with the first observation of an episode, then :meth:`act` on
    each observation; ``done`` turns True once every task's motion has been played
    (after which the arm holds still). ``shuffle`` draws a new task order per episode.
    """

    def __init__(
        self,
        env: gym.Env,
        tasks: Sequence[str] = SOLVABLE_TASKS,
        rng: np.random.Generator | None = None,
        *,
        shuffle: bool = False,
    ):
        self.tasks = validate_solvable(tasks)
        self.shuffle = shuffle
        self.rng = rng if rng is not None else np.random.default_rng()
        self._arm = _ArmController(env)
        self._planners = {
            "kettle": self._plan_kettle,
            "microwave": self._plan_microwave,
            "light switch": self._plan_light_switch,
            "slide cabinet": self._plan_slide_cabinet,
            "bottom burner": self._plan_bottom_burner,
        }
        self.order: list[str] = []
        self.done = True
        self._current: str | None = None
        self._queue: list[str] = []
        self._waypoints: list[Waypoint] = []
        self._steps_on_waypoint = 0
        self._held = 0
        self._home = self._arm.data.qpos[ARM].copy()
        self._hold: Waypoint | None = None
        self._style = _Style.draw(self.rng)

    @property
    def current_task(self) -> str | None:
        """The task whose motion is being played, None before the first and when done."""
        return None if self.done else self._current

    def reset(
        self,
        obs: dict | None = None,
        rng: np.random.Generator | None = None,
        order: Sequence[str] | None = None,
    ) -> None:
        """Start a new episode (``obs`` is accepted for the usual policy signature; the
        plan reads the sim). A new ``rng`` replaces the one given at construction;
        ``order`` (solvable tasks, e.g. a subset drawn per episode) replaces the
        configured tasks and their shuffling for this episode."""
        if rng is not None:
            self.rng = rng
        self._style = _Style.draw(self.rng)
        if order is not None:
            self.order = validate_solvable(order)
        elif self.shuffle:
            self.order = [str(t) for t in self.rng.permutation(self.tasks)]
        else:
            self.order = list(self.tasks)
        self._queue = list(self.order)
        self._home = self._arm.data.qpos[ARM].copy()
        self._waypoints = []
        self._hold = None
        self.done = False
        self._next_task()

    def act(self, obs: dict | None = None) -> np.ndarray:
        """The action for the current state (``obs`` unused: the sim is read directly)."""
        if self.done:
            return self._arm.action(self._hold_here())
        waypoint = self._waypoints[0]
        position_error, rotation_error = self._arm.errors(waypoint)
        reached = position_error < waypoint.tolerance and rotation_error < waypoint.turn_tolerance
        if reached or self._held or self._steps_on_waypoint >= waypoint.max_steps:
            self._held += 1
            if self._held > waypoint.pause:
                self._advance()
                return self.act(obs)
        self._steps_on_waypoint += 1
        return self._arm.action(waypoint)

    def _advance(self) -> None:
        self._waypoints.pop(0)
        self._steps_on_waypoint = 0
        self._held = 0
        if not self._waypoints:
            self._next_task()

    def _next_task(self) -> None:
        self._steps_on_waypoint = 0
        self._held = 0
        if not self._queue:
            self.done = True
            return
        self._current = self._queue.pop(0)
        self._waypoints = self._planners[self._current]()
        if self._queue:
            self._waypoints.append(self._go_home())

    def _go_home(self) -> Waypoint:
        """Back to (about) the reset posture in joint space. Every task's plan then
        starts from the arm configuration it was tuned from: Cartesian moves from
        wherever the last task left the arm can end in a branch of the IK where,
        say, the knob cannot be pushed hard enough."""
        home = self._home + self.rng.uniform(-0.05, 0.05, size=self._home.size)
        position, rotation = self._arm.grip_pose()
        return Waypoint(
            position, rotation, OPEN, self._speed(0.12), tolerance=0.08, max_steps=30, joints=home
        )

    def _hold_here(self) -> Waypoint:
        if self._hold is None:
            position, rotation = self._arm.grip_pose()
            self._hold = Waypoint(position, rotation, OPEN, speed=0.01)
        return self._hold

    # -- planning helpers ---------------------------------------------------------------

    def _site(self, name: str) -> np.ndarray:
        return self._arm.data.site_xpos[self._arm.model.site(name).id].copy()

    def _jitter(self, scale: float) -> np.ndarray:
        return self.rng.uniform(-scale, scale, size=3)

    def _speed(self, base: float) -> float:
        return base * self._style.speed

    def _pause(self, base: int = 0) -> int:
        extra = (
            int(self.rng.integers(1, 4)) if self.rng.random() < self._style.pause_probability else 0
        )
        return base + extra

    def _release(self, position: np.ndarray, rotation: np.ndarray, gripper: float) -> Waypoint:
        """Open or close the gripper where the hand is, whether or not it got there."""
        return Waypoint(position, rotation, gripper, 0.01, tolerance=np.inf, pause=self._pause(4))

    def _retreat(
        self,
        start: np.ndarray,
        rotation: np.ndarray,
        gripper: float,
        back: tuple[float, float] = (0.10, 0.15),
        clear: tuple[float, float, float] = (0.0, -0.03, 0.05),
    ) -> list[Waypoint]:
        """Back out along the approach axis (``back``: range of distances), then move
        by ``clear``, so the next transit starts away from what was just handled."""
        out = start - float(self.rng.uniform(*back)) * rotation[:, 2]
        clear_of_it = out + np.array(clear) + self._jitter(0.02)
        return [
            Waypoint(
                out,
                rotation,
                gripper,
                self._speed(0.03),
                0.03,
                TRANSIT_TURN_TOLERANCE,
                max_steps=20,
            ),
            Waypoint(
                clear_of_it,
                rotation,
                gripper,
                self._speed(0.035),
                0.04,
                TRANSIT_TURN_TOLERANCE,
                max_steps=20,
            ),
        ]

    def _approach(self, contact: np.ndarray, rotation: np.ndarray, gripper: float) -> Waypoint:
        start = contact - self._style.approach * rotation[:, 2] + self._jitter(0.01)
        return Waypoint(
            start, rotation, gripper, self._speed(0.035), 0.02, TRANSIT_TURN_TOLERANCE, max_steps=50
        )

    # -- the tasks ----------------------------------------------------------------------

    def _plan_kettle(self) -> list[Waypoint]:
        """Grip the handle bar from behind with the fingers above and below it, lift,
        carry by the kettle's offset to its goal burner, set down, let go."""
        model, data = self._arm.model, self._arm.data
        handle = self._site("kettle_site")
        address = model.jnt_qposadr[model.joint("kettle").id]
        kettle = data.qpos[address : address + 3].copy()
        goal = OBS_ELEMENT_GOALS["kettle"][:3]
        rotation = FACING_KITCHEN @ _rot_z(-np.pi / 2)
        grasp = handle + np.array([self.rng.uniform(-0.015, 0.015), 0.0, 0.0])
        lift = np.array([0.0, 0.0, self.rng.uniform(0.05, 0.09)])
        placed = grasp + (goal - kettle) + np.array([0.0, 0.0, 0.01])
        return [
            self._approach(grasp, rotation, OPEN),
            Waypoint(grasp, rotation, OPEN, self._speed(0.015), tolerance=0.005, max_steps=30),
            Waypoint(grasp, rotation, CLOSED, 0.01, tolerance=np.inf, pause=self._pause(5)),
            Waypoint(grasp + lift, rotation, CLOSED, self._speed(0.015), tolerance=0.015),
            Waypoint(placed + lift, rotation, CLOSED, self._speed(0.025), tolerance=0.015),
            Waypoint(placed, rotation, CLOSED, self._speed(0.012), tolerance=0.01, max_steps=25),
            self._release(placed, rotation, OPEN),
            *self._retreat(placed, rotation, OPEN),
        ]

    def _plan_microwave(self) -> list[Waypoint]:
        """Grip the vertical handle and walk it round the door's hinge. The hand points
        down a little and does not turn with the door: from the reset pose's arm
        configuration (joint 2 at its limit) that is what keeps the open door in reach."""
        model, data = self._arm.model, self._arm.data
        handle = self._site("microhandle_site")
        joint = model.joint("microwave").id
        hinge = data.xanchor[joint].copy()
        door = float(data.qpos[model.jnt_qposadr[joint]])
        rotation = _rot_x(-float(self.rng.uniform(0.3, 0.45))) @ FACING_KITCHEN
        # A little past the bar's axis, so the pads hold it while it is pulled back.
        grasp = (
            handle + 0.006 * rotation[:, 2] + np.array([0.0, 0.0, self.rng.uniform(-0.03, 0.03)])
        )
        radius = grasp - hinge
        opening = float(self.rng.uniform(0.75, 0.9))
        waypoints = [
            self._approach(grasp, rotation, OPEN),
            Waypoint(grasp, rotation, OPEN, self._speed(0.015), tolerance=0.008, max_steps=20),
            Waypoint(grasp, rotation, CLOSED, 0.01, tolerance=np.inf, pause=self._pause(4)),
        ]
        for fraction in np.linspace(0.0, 1.0, 7)[1:]:
            angle = -opening * fraction - door
            position = hinge + _rot_z(angle) @ radius
            waypoints.append(
                Waypoint(
                    position, rotation, CLOSED, self._speed(0.015), tolerance=0.02, max_steps=10
                )
            )
        last = waypoints[-1]
        waypoints.append(self._release(last.position, rotation, OPEN))
        # Only just off the bar, then back towards the robot: the open door's handle
        # is near the edge of the arm's reach.
        return waypoints + self._retreat(
            last.position, rotation, OPEN, back=(0.06, 0.08), clear=(0.2, 0.0, 0.1)
        )

    def _plan_light_switch(self) -> list[Waypoint]:
        """Put the closed fingers right of the switch lever and sweep it left."""
        lever = self._site("light_site")
        contact = lever + np.array([0.055, 0.005, self.rng.uniform(-0.006, 0.006)])
        pushed = contact - np.array([self.rng.uniform(0.14, 0.17), 0.0, 0.0])
        return [
            self._approach(contact, FACING_KITCHEN, CLOSED),
            Waypoint(contact, FACING_KITCHEN, CLOSED, self._speed(0.015), tolerance=0.006),
            Waypoint(pushed, FACING_KITCHEN, CLOSED, self._speed(0.015), tolerance=0.01),
            *self._retreat(pushed, FACING_KITCHEN, CLOSED),
        ]

    def _plan_slide_cabinet(self) -> list[Waypoint]:
        """Put the closed fingers left of the door's handle and push it right."""
        handle = self._site("slide_site")
        contact = handle + np.array([-0.06, 0.0, self.rng.uniform(-0.05, 0.05)])
        pushed = contact + np.array([self.rng.uniform(0.26, 0.34), 0.0, 0.0])
        return [
            self._approach(contact, FACING_KITCHEN, CLOSED),
            Waypoint(contact, FACING_KITCHEN, CLOSED, self._speed(0.015), tolerance=0.008),
            Waypoint(pushed, FACING_KITCHEN, CLOSED, self._speed(0.02), tolerance=0.015),
            *self._retreat(pushed, FACING_KITCHEN, CLOSED),
        ]

    def _plan_bottom_burner(self) -> list[Waypoint]:
        """Push the lower half of the knob's tab round the knob's axis (world y) with the
        closed fingers. Pushing needs no wrist roll: with the hand level at this height,
        wrist joint 6 is already at its limit, so the hand points down a little too."""
        knob = self._site("knob2_site")
        rotation = _rot_x(-float(self.rng.uniform(0.35, 0.5))) @ FACING_KITCHEN
        # Right of the tab's lower half, the fingertips short of the knob's base disc.
        lever = np.array([0.04, -0.022, -self.rng.uniform(0.022, 0.028)])
        turn = float(self.rng.uniform(1.15, 1.35))
        waypoints = [
            self._approach(knob + lever, rotation, CLOSED),
            Waypoint(knob + lever, rotation, CLOSED, self._speed(0.012), tolerance=0.006),
        ]
        for angle in np.linspace(0.0, turn, 6)[1:]:
            c, s = np.cos(angle), np.sin(angle)
            arc = np.array([c * lever[0] + s * lever[2], lever[1], -s * lever[0] + c * lever[2]])
            # The knob is heavily damped (0.5 N m turns it at 0.25 rad/s): a long
            # step keeps the servos pushing hard.
            waypoints.append(
                Waypoint(
                    knob + arc, rotation, CLOSED, 0.03, 0.008, turn_tolerance=0.1, max_steps=12
                )
            )
        return waypoints + self._retreat(waypoints[-1].position, rotation, CLOSED)


@dataclass
class EpisodeResult:
    """One expert episode: the step (1-based, the env.step call) at which each task was
    first completed, how many steps ran, and the tasks the expert set out to do."""

    seed: int
    steps: int
    completions: dict[str, int] = field(default_factory=dict)
    order: list[str] = field(default_factory=list)

    def solved(self, task: str) -> bool:
        return task in self.completions


def run_episode(
    env: gym.Env,
    expert: KitchenExpert,
    seed: int,
    max_steps: int | None = None,
    *,
    stop_when_done: bool = True,
    order: Sequence[str] | None = None,
    stop_when_completed: bool = False,
) -> EpisodeResult:
    """Play one seeded episode and report when each task got done (by the env's own
    ``step_task_completions``). It ends when the env terminates or truncates, after
    ``max_steps``, with ``stop_when_done`` once the expert has played every task, and
    with ``stop_when_completed`` at the step where the last of the expert's tasks is
    completed (what the env's own termination does when they are all its tasks).
    ``order`` is passed to :meth:`KitchenExpert.reset`."""
    obs, _ = env.reset(seed=seed)
    expert.reset(obs, rng=np.random.default_rng(seed), order=order)
    result = EpisodeResult(seed=seed, steps=0, order=list(expert.order))
    while max_steps is None or result.steps < max_steps:
        obs, _, terminated, truncated, info = env.step(expert.act(obs))
        result.steps += 1
        for task in info.get("step_task_completions", ()):
            result.completions.setdefault(task, result.steps)
        completed = stop_when_completed and set(expert.order) <= set(result.completions)
        if terminated or truncated or completed or (stop_when_done and expert.done):
            break
    return result
