"""The dynamic mode's physics: N URDF Kheperas, their wheels driven by velocity motors, contacts and
friction by Bullet at ``physics_hz``. The contact model is a Khepera's: the smooth cylindrical body
(friction SHELL_FRICTION) meets the arena's solids, the wheels only the floor, and a contact point
within TOUCH_M of a solid is a touch.

Each robot lives in a Bullet world of its own. One world for all was tried and measured: with the
collision filter below no two robots' links ever collide, and with the contacts solved in body
order N robots in one world live what N worlds of one live, bit for bit. But Bullet's broadphase
pairs every two overlapping bounding boxes before the filter rejects the pair, so robots that
share a start pose (every batch of an evolution or an assessment does) cost it N^2 pairs a
physics step: 100 robots at one pose took 3.6 times as long a robot-step as 100 worlds of one,
and robots apart no less. The Python around the physics steps, and the touches read after each,
take about a tenth of a batch's time: Bullet's physics is the cost (``bench``)."""

from __future__ import annotations

import numpy as np

from ..robot import Profile
from .arena import OBSTACLE_GROUP, Arena, build_bodies
from .bullet import pb
from .urdf import urdf_path

# Collision filter groups beside the solids' OBSTACLE_GROUP. A pair collides when either
# one's mask takes the other's group; no solid's mask takes WHEEL_GROUP, so the wheels touch the
# floor only (and no robot's takes ROBOT_GROUP or WHEEL_GROUP: robots in one world never meet).
ROBOT_GROUP, GROUND_GROUP, WHEEL_GROUP = 2, 4, 8
# Friction coefficients (Bullet's product of the two bodies' values): rubber-tyred wheels on the
# floor (1.0 x the plane's 0.5), and a smooth plastic shell against walls and posts: 0.2, the
# static friction of an ABS-polycarbonate moulding against itself (Shackelford, CRC Materials
# Science and Engineering Handbook, 2001, Table 399).
WHEEL_FRICTION, SHELL_FRICTION = 1.0, 0.2
# A contact point this near is a touch. A body resting against a post has its contact points
# wander by tenths of a millimetre: at 0.1 mm one rest counted as 25 collisions.
TOUCH_M = 5e-4
MOTOR_TORQUE_N_M = 0.05


class Bodies:
    """The robots of a ``World`` as Bullet bodies, each in its own world with the arena's solids
    and a floor: placed, driven and stepped all at once."""

    def __init__(self, arena: Arena, n: int, pr: Profile, physics_hz: float):
        self.n, self.pr, self.physics_hz = n, pr, physics_hz
        self.clients, self.bodies = [], []
        for _ in range(n):
            c = pb.connect(pb.DIRECT)
            self.clients.append(c)
            self.solids = set(build_bodies(arena, c, OBSTACLE_GROUP | ROBOT_GROUP))   # the same ids in each
            self._floor(c)
            self.bodies.append(self._robot(c))
        self.worlds = list(zip(self.clients, range(n), self.bodies))   # (client, robot, body)

    def _floor(self, c: int) -> None:
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(1.0 / self.physics_hz, physicsClientId=c)
        # contacts solved in the order of the bodies' ids, not of the pairs' creation
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        plane = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c),
                                  physicsClientId=c)
        pb.setCollisionFilterGroupMask(plane, -1, GROUND_GROUP, ROBOT_GROUP | WHEEL_GROUP,
                                       physicsClientId=c)
        for solid in self.solids:
            pb.changeDynamics(solid, -1, lateralFriction=1.0, physicsClientId=c)

    def close(self) -> None:
        for c in self.clients:
            if pb.isConnected(c):
                pb.disconnect(c)
        self.clients = []

    def _robot(self, c: int) -> int:
        b = pb.loadURDF(str(urdf_path()), [0, 0, self.pr.wheel_radius_m], physicsClientId=c)
        names = {pb.getJointInfo(b, j, physicsClientId=c)[12].decode(): j
                 for j in range(pb.getNumJoints(b, physicsClientId=c))}
        self.wheels = [names["wheel_left"], names["wheel_right"]]
        self.ir_links = [names[f"ir{i}"] for i in range(8)]
        # a Khepera's body is a smooth cylinder and its wheels sit inside it: the wheels grip
        # the ground only (their spheres would stick out 7 mm beyond the body and catch posts)
        for link in [-1] + list(names.values()):
            group, mask = ((WHEEL_GROUP, GROUND_GROUP) if link in self.wheels
                           else (ROBOT_GROUP, OBSTACLE_GROUP | GROUND_GROUP))
            pb.setCollisionFilterGroupMask(b, link, group, mask, physicsClientId=c)
        for name, j in names.items():
            friction = WHEEL_FRICTION if name.startswith("wheel") else 0.0
            pb.changeDynamics(b, j, lateralFriction=friction, physicsClientId=c)
        # the solids' friction is 1 (set above), so the body's against them is SHELL_FRICTION
        pb.changeDynamics(b, -1, lateralFriction=SHELL_FRICTION, physicsClientId=c)
        for j in self.wheels:   # free the wheels from the default motor
            pb.setJointMotorControl2(b, j, pb.VELOCITY_CONTROL, force=0, physicsClientId=c)
        return b

    def place(self, x, y, th) -> None:
        """Each robot at rest on the floor at (x, y), heading th (radians)."""
        for c, k, b in self.worlds:
            com_z = pb.getDynamicsInfo(b, -1, physicsClientId=c)[3][2]
            pb.resetBasePositionAndOrientation(b, [x[k], y[k], self.pr.wheel_radius_m + com_z],
                                              pb.getQuaternionFromEuler([0, 0, th[k]]),
                                              physicsClientId=c)
            for j in self.wheels:
                pb.resetJointState(b, j, 0.0, 0.0, physicsClientId=c)

    def shell(self, factor: np.ndarray) -> None:
        """Each robot's shell friction against the solids: SHELL_FRICTION times its factor (N,)."""
        for c, k, b in self.worlds:
            pb.changeDynamics(b, -1, lateralFriction=SHELL_FRICTION * factor[k], physicsClientId=c)

    def step(self, v, w, dt: np.ndarray) -> np.ndarray:
        """Drive the wheels at the speeds that give (v, w) and let each robot's dt (N,) pass in
        physics steps (at least one, unless dt is 0); which robots touched a solid within TOUCH_M
        at the end of any of them."""
        pr = self.pr
        half_b = pr.wheel_base_m / 2
        wl, wr = (v - w * half_b) / pr.wheel_radius_m, (v + w * half_b) / pr.wheel_radius_m
        for c, k, b in self.worlds:
            pb.setJointMotorControlArray(b, self.wheels, pb.VELOCITY_CONTROL,
                                        targetVelocities=[wl[k], wr[k]],
                                        forces=[MOTOR_TORQUE_N_M] * 2, physicsClientId=c)
        touching = np.zeros(self.n, bool)
        solids = self.solids
        steps = [max(1, int(round(d * self.physics_hz))) if d > 0 else 0 for d in dt]
        for i in range(max(steps)):
            for c, k, b in self.worlds:
                if i >= steps[k]:
                    continue
                pb.stepSimulation(physicsClientId=c)
                if not touching[k]:   # the body's contacts: the skids and wheels never reach a solid
                    touching[k] = any(cp[2] in solids and cp[8] < TOUCH_M for cp in
                                      pb.getContactPoints(bodyA=b, linkIndexA=-1, physicsClientId=c))
        return touching

    def poses(self, wheel_travel_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y, heading (N,) of the bodies; each wheel's travel (N, 2) written into the array."""
        r = self.pr.wheel_radius_m
        pos = np.empty((self.n, 3))
        for c, k, b in self.worlds:
            xyz, orn = pb.getBasePositionAndOrientation(b, physicsClientId=c)
            pos[k] = xyz[0], xyz[1], pb.getEulerFromQuaternion(orn)[2]
            for side, js in enumerate(pb.getJointStates(b, self.wheels, physicsClientId=c)):
                wheel_travel_m[k, side] = js[0] * r
        return pos[:, 0], pos[:, 1], pos[:, 2]

    def sensor_poses(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x, y, heading (N, 8) of the IR sensors' frames, tilts and all."""
        sx, sy, sth = (np.empty((self.n, 8)) for _ in range(3))
        for c, k, b in self.worlds:
            for i, st in enumerate(pb.getLinkStates(b, self.ir_links, physicsClientId=c)):
                sx[k, i], sy[k, i] = st[4][0], st[4][1]
                sth[k, i] = pb.getEulerFromQuaternion(st[5])[2]
        return sx, sy, sth
