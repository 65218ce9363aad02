"""One Pinocchio model holding both arms, for distance queries between them.

Built from the single-arm URDF: every link/joint name is prefixed with ``left_`` / ``right_`` and
both copies hang from a ``world`` link through fixed joints at the mounts of ``DualArm``. The finger
joints are locked open, so the model's configuration is exactly the 14-vector (left, then right).
"""
from __future__ import annotations

import copy
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from kinematics.dual_arm import ARM_DOF, FINGER_JOINTS, DualArm
from kinematics.errors import ConfigError


def dual_arm_urdf_xml(dual_arm: DualArm) -> str:
    """URDF text of both arms mounted in the world frame, names prefixed by arm."""
    try:
        src = ET.parse(dual_arm.urdf_path).getroot()
    except ET.ParseError as exc:
        raise ConfigError(f"cannot parse URDF {dual_arm.urdf_path}: {exc}") from exc
    robot = ET.Element("robot", name="dual_gen3")
    ET.SubElement(robot, "link", name="world")
    for arm in dual_arm.ARMS:
        for el in src:
            if el.tag not in ("link", "joint"):
                continue
            e = copy.deepcopy(el)
            e.set("name", f"{arm}_{e.get('name')}")
            for tag in ("parent", "child"):
                ref = e.find(tag)
                if ref is not None:
                    ref.set("link", f"{arm}_{ref.get('link')}")
            for mat in e.iter("material"):
                mat.set("name", f"{arm}_{mat.get('name')}")
            robot.append(e)
        base = dual_arm.base_pose(arm)
        yaw = float(np.arctan2(base.rotation[1, 0], base.rotation[0, 0]))
        mount = ET.SubElement(robot, "joint", name=f"{arm}_mount", type="fixed")
        ET.SubElement(mount, "parent", link="world")
        ET.SubElement(mount, "child", link=f"{arm}_base_link")
        ET.SubElement(mount, "origin", xyz=" ".join(repr(float(v)) for v in base.position_m), rpy=f"0 0 {yaw!r}")
    return ET.tostring(robot, encoding="unicode")


def build_dual_collision_model(dual_arm: DualArm) -> tuple[pin.Model, pin.GeometryModel]:
    """(14-DoF model, its collision geometry) with both arms in the world frame."""
    xml = dual_arm_urdf_xml(dual_arm)
    full = pin.buildModelFromXML(xml)
    geom = pin.buildGeomFromUrdfString(full, xml, pin.GeometryType.COLLISION)
    locked = [full.getJointId(f"{arm}_{j}") for arm in dual_arm.ARMS for j in FINGER_JOINTS]
    model, geom = pin.buildReducedModel(full, geom, locked, pin.neutral(full))
    expected = [f"{arm}_joint_{i}" for arm in dual_arm.ARMS for i in range(1, ARM_DOF + 1)]
    if list(model.names)[1:] != expected or model.nq != 2 * ARM_DOF:
        raise ConfigError(f"dual-arm model joints {list(model.names)[1:]} do not match the 14-vector {expected}")
    return model, geom
