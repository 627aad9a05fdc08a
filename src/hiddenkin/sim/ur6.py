"""``ur6``: a 6-DoF arm of primitive geometry with a two-finger parallel gripper, as MJCF.

The kinematics are those of a UR5e (shoulder pan, shoulder lift, elbow, three wrist
joints; link lengths 0.1625, 0.425, 0.3922 m, wrist offsets 0.1333, 0.0997, 0.0996 m,
the lateral shoulder and elbow offsets), the geometry cylinders and boxes (cheap for
the depth cameras' rays), the hand the floating gripper's (pads of the same size and
friction, each finger opening 0 to 0.04 m as the Franka's do, so every benchmark handle
fits between them). Nothing is downloaded: the file is written here, like the cabinets.

The ``ee`` site follows the robots' shared frame (:mod:`hiddenkin.sim.robots`: z the
approach, y the closing axis, 2 cm behind the fingertips); the gripper's actuators are
``finger0`` (+y side) and ``finger1``; every joint has a position actuator of the same
name; the keyframe ``home`` is the ready posture (the hand horizontal, approach along +x,
at the Franka's ready height above its base), the numeric ``mount_height`` its pedestal.
:func:`ur6_xml` is the file's text; ``hiddenkin assets robot --out DIR`` writes it, to be
loaded by path like any arm (``--robot DIR/ur6.xml --ee-site ee --gripper-actuators
finger0,finger1``: the same robot as ``--robot ur6``).
"""

from __future__ import annotations

from pathlib import Path

from hiddenkin.sim.joint_tables import FINGER_MAX

__all__ = ["UR6_JOINTS", "UR6_HOME", "UR6_GRIPPER", "ur6_xml", "write_ur6"]

UR6_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
"""The arm's joints, base to flange."""

UR6_GRIPPER = ("finger0", "finger1")
"""The gripper's actuators (finger 0 on the ``ee`` frame's +y side, finger 1 on -y)."""

UR6_HOME = (-0.26538, 0.30853, 1.10239, 1.73150, 1.30544, 1.57080)
"""The ready posture (rad): the ``ee`` site 0.746 m in front of the base and 0.53 m above
it, approach along +x, closing axis along -y; on its 0.22 m pedestal (the file's numeric
``mount_height``, which puts the shoulder at the Franka's shoulder height) that is the
Franka's ready pose relative to its sliding base."""


def ur6_xml() -> str:
    """The arm's MJCF (a standalone file: compiler, defaults, bodies, actuators, keyframe)."""
    home = " ".join(f"{q:.5f}" for q in UR6_HOME)
    fm = FINGER_MAX
    return f"""<mujoco model="ur6">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="ur6">
      <joint armature="0.1" damping="50"/>
      <geom contype="1" conaffinity="0" condim="3" friction="0.8 0.01 0.001" group="0"
            rgba="0.55 0.6 0.65 1"/>
      <position kp="870" forcerange="-150 150"/>
      <default class="wrist">
        <joint armature="0.05" damping="6"/>
        <position kp="120" forcerange="-28 28"/>
      </default>
      <default class="finger">
        <joint type="slide" range="0 {fm}" armature="0.05" damping="2"/>
        <position kp="6000" kv="50" ctrlrange="0 {fm}" forcerange="-70 70"/>
      </default>
      <default class="pad">
        <geom condim="4" friction="1.5 0.02 0.002" rgba="0.15 0.15 0.15 1"
              solref="0.005 1" solimp="0.95 0.99 0.001"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="base_link" childclass="ur6">
      <geom name="base" type="cylinder" size="0.075 0.04" pos="0 0 0.04" mass="4"/>
      <body name="shoulder_link" pos="0 0 0.1625">
        <joint name="shoulder_pan" axis="0 0 1" range="-6.2832 6.2832"/>
        <inertial pos="0 0 0" mass="2.7" diaginertia="0.0075 0.0075 0.005"/>
        <geom name="shoulder" type="cylinder" size="0.06 0.065" pos="0 0.06 0"
              quat="0.70711 0.70711 0 0"/>
        <body name="upper_arm_link" pos="0 0.138 0">
          <joint name="shoulder_lift" axis="0 1 0" range="-6.2832 6.2832"/>
          <inertial pos="0 0 0.2125" mass="3.0" diaginertia="0.048 0.048 0.0054"/>
          <geom name="upper_arm" type="cylinder" fromto="0 0 0.06 0 0 0.37" size="0.05"/>
          <body name="forearm_link" pos="0 -0.131 0.425">
            <joint name="elbow" axis="0 1 0" range="-3.1416 3.1416"/>
            <inertial pos="0 0 0.196" mass="2.0" diaginertia="0.027 0.027 0.0035"/>
            <geom name="elbow" type="cylinder" size="0.05 0.07" pos="0 0.06 0"
                  quat="0.70711 0.70711 0 0"/>
            <geom name="forearm" type="cylinder" fromto="0 0 0.06 0 0 0.34" size="0.04"/>
            <body name="wrist_1_link" pos="0 0 0.3922">
              <joint name="wrist_1" class="wrist" axis="0 1 0" range="-6.2832 6.2832"/>
              <inertial pos="0 0.127 0" mass="1.2" diaginertia="0.0025 0.0025 0.0022"/>
              <geom name="wrist_1" type="cylinder" size="0.04 0.06" pos="0 0.07 0"
                    quat="0.70711 0.70711 0 0"/>
              <body name="wrist_2_link" pos="0 0.1333 0">
                <joint name="wrist_2" class="wrist" axis="0 0 1" range="-6.2832 6.2832"/>
                <inertial pos="0 0 0.0997" mass="1.2" diaginertia="0.0025 0.0025 0.0022"/>
                <geom name="wrist_2" type="cylinder" size="0.04 0.05" pos="0 0 0.06"/>
                <body name="wrist_3_link" pos="0 0 0.0997">
                  <joint name="wrist_3" class="wrist" axis="0 1 0" range="-6.2832 6.2832"/>
                  <inertial pos="0 0.07 0" mass="0.25" diaginertia="0.0002 0.0002 0.0002"/>
                  <geom name="wrist_3" type="cylinder" size="0.035 0.035" pos="0 0.06 0"
                        quat="0.70711 0.70711 0 0"/>
                  <body name="hand" pos="0 0.2111 0" quat="0.70711 -0.70711 0 0">
                    <site name="ee" pos="0 0 0" size="0.005" rgba="1 0 0 0.5" group="4"/>
                    <geom name="palm" type="box" pos="0 0 -0.055" size="0.025 0.055 0.012"
                          mass="0.5"/>
                    <geom name="wrist" type="cylinder" pos="0 0 -0.09" size="0.02 0.025"
                          mass="0.2"/>
                    <body name="finger0">
                      <joint name="finger0" class="finger" axis="0 1 0"/>
                      <geom name="finger0_link" type="box" pos="0 0.012 -0.03"
                            size="0.01 0.004 0.015" mass="0.03"/>
                      <geom name="finger0_pad" class="pad" type="box" pos="0 0.006 -0.004"
                            size="0.011 0.004 0.024" mass="0.02"/>
                    </body>
                    <body name="finger1">
                      <joint name="finger1" class="finger" axis="0 -1 0"/>
                      <geom name="finger1_link" type="box" pos="0 -0.012 -0.03"
                            size="0.01 0.004 0.015" mass="0.03"/>
                      <geom name="finger1_pad" class="pad" type="box" pos="0 -0.006 -0.004"
                            size="0.011 0.004 0.024" mass="0.02"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="finger0" body2="finger1"/>
  </contact>
  <actuator>
    <position name="shoulder_pan" joint="shoulder_pan" class="ur6" ctrlrange="-6.2832 6.2832"/>
    <position name="shoulder_lift" joint="shoulder_lift" class="ur6"
              ctrlrange="-6.2832 6.2832"/>
    <position name="elbow" joint="elbow" class="ur6" ctrlrange="-3.1416 3.1416"/>
    <position name="wrist_1" joint="wrist_1" class="wrist" ctrlrange="-6.2832 6.2832"/>
    <position name="wrist_2" joint="wrist_2" class="wrist" ctrlrange="-6.2832 6.2832"/>
    <position name="wrist_3" joint="wrist_3" class="wrist" ctrlrange="-6.2832 6.2832"/>
    <position name="finger0" joint="finger0" class="finger"/>
    <position name="finger1" joint="finger1" class="finger"/>
  </actuator>
  <custom>
    <numeric name="mount_height" data="0.22"/>
  </custom>
  <keyframe>
    <key name="home" qpos="{home} {fm} {fm}" ctrl="{home} {fm} {fm}"/>
  </keyframe>
</mujoco>
"""


def write_ur6(folder: str | Path) -> Path:
    """Write ``ur6.xml`` into ``folder`` (created); returns its path."""
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    p = d / "ur6.xml"
    p.write_text(ur6_xml())
    return p
