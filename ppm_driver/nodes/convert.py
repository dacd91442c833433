"""Conversions between the kinematics layer's types and ROS messages (no math beyond copying).

The platform's orientation is the tilt ``beta`` about the rail-parallel axis (y) through the
reference point E; as a quaternion that is ``(x, y, z, w) = (0, sin(beta/2), 0, cos(beta/2))``
(REP 103: right-handed, radians).
"""

import math
from typing import Optional, Sequence

from geometry_msgs.msg import Quaternion
from ppm_interfaces.msg import (AssemblyMode as AssemblyModeMsg,
                                AssemblyModeSolution, SingularityMargins as MarginsMsg,
                                WorkingMode as WorkingModeMsg, WorkingModeSolution)

from ppm_driver import kinematics

#: Fields of kinematics.SingularityMargins that ppm_interfaces/SingularityMargins carries.
MARGIN_FIELDS = tuple(name for name in kinematics.MARGIN_FIELDS
                      if name in MarginsMsg.get_fields_and_field_types())

NAN = float('nan')


def quaternion_about_y(beta: float) -> Quaternion:
    """Return the unit quaternion of a rotation by ``beta`` [rad] about the y axis."""
    return Quaternion(x=0.0, y=math.sin(beta / 2.0), z=0.0, w=math.cos(beta / 2.0))


def working_mode_msg(mode: Optional['kinematics.WorkingMode']) -> WorkingModeMsg:
    """Return the WorkingMode message; all zeros (unknown) for None."""
    if mode is None:
        return WorkingModeMsg()
    return WorkingModeMsg(u=int(mode.u), w=int(mode.w), v=int(mode.v))


def assembly_mode_msg(mode: Optional['kinematics.AssemblyMode']) -> AssemblyModeMsg:
    """Return the AssemblyMode message; all zeros (unknown) for None."""
    if mode is None:
        return AssemblyModeMsg()
    return AssemblyModeMsg(m=int(mode.m), n=int(mode.n), q=int(mode.q))


def margins_msg(margins: 'kinematics.SingularityMargins',
                report: 'kinematics.SingularityReport') -> MarginsMsg:
    """Return the margins message with the classifier's nearest singularity and level.

    The message has the contract's seven fields; a margin the kinematics layer computes beyond
    them (``parallel_leg3``) still counts in ``nearest`` and ``level``.
    """
    message = MarginsMsg(nearest=report.nearest, level=report.level)
    for name in MARGIN_FIELDS:
        setattr(message, name, float(getattr(margins, name)))
    return message


def undefined_margins() -> MarginsMsg:
    """Return a margins message for a configuration that does not exist: NaN, no level."""
    message = MarginsMsg(nearest='', level='undefined')
    for name in MARGIN_FIELDS:
        setattr(message, name, NAN)
    return message


def joints_list(joints: Optional['kinematics.Joints']) -> list:
    """Return [y1, y2, y3] in metres; NaN for None."""
    if joints is None:
        return [NAN, NAN, NAN]
    return [float(value) for value in joints.as_array()]


def working_mode_solutions(solutions: Sequence) -> list:
    """Return the messages of kinematics.solve_inverse_all's entries."""
    return [WorkingModeSolution(mode=working_mode_msg(entry.mode), real=bool(entry.real),
                                joints=joints_list(entry.joints if entry.real else None))
            for entry in solutions]


def assembly_mode_solutions(solutions: Sequence) -> list:
    """Return the messages of kinematics.solve_forward_all's entries."""
    messages = []
    for entry in solutions:
        pose = entry.pose if entry.real else None
        messages.append(AssemblyModeSolution(
            mode=assembly_mode_msg(entry.mode), real=bool(entry.real),
            y=NAN if pose is None else float(pose.y),
            z=NAN if pose is None else float(pose.z),
            beta=NAN if pose is None else float(pose.beta)))
    return messages
