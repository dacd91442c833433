"""Node ``kinematics``: services ``solve_ik`` and ``solve_fk`` over ppm_driver.kinematics.

A request that has no answer (non-finite input, far outside the mechanism, unreachable in the
configured modes, too close to a singularity) is answered with ``success: false`` and a message
naming the reason. An IK answer is a pose the configured assembly mode maps back onto itself
(``solve_inverse_checked``): a pose whose joints would put the platform into another assembly
branch is refused, naming the mode it would need. The joints or pose and the margins are
filled in where they exist (a singular configuration: how close it is); where they do not,
joints and pose are NaN and the margins NaN with level ``undefined``.
"""

from typing import List, Optional

from ppm_interfaces.srv import SolveFK, SolveIK
from rclpy.node import Node

from ppm_driver import kinematics
from ppm_driver.nodes import convert
from ppm_driver.nodes.params.catalog import known_parameter_names
from ppm_driver.nodes.params.kinematics import NODE_NAME, PARAMETERS
from ppm_driver.nodes.params.spec import check_overrides, declare_parameters, NODE_OPTIONS
from ppm_driver.nodes.runtime.runner import checked, run_nodes

#: What a small margin means, by SingularityMargins field.
MARGIN_MEANINGS = {
    'serial_leg2': 'leg B2C2 near vertical (serial singularity, Fig. 7(A))',
    'serial_leg3': 'leg B3C3 near vertical (serial singularity, Fig. 7(C))',
    'serial_c3f': 'C3 near level with F (serial singularity, Fig. 7(B))',
    'parallel_leg2': 'E near level with B2 (parallel singularity)',
    'parallel_theta': 'E, F and C3 near aligned (parallel singularity, Section 6)',
    'parallel_leg3': 'C3 near level with B3 (parallel singularity)',
    'knee': 'B1, C1 and D near aligned (knee of chain A)',
    'stroke': 'a slider at or beyond its stroke end (joint limits)',
}


def singularity_reason(margins: 'kinematics.SingularityMargins',
                       report: 'kinematics.SingularityReport') -> Optional[str]:
    """Return why a configuration is refused as singular, or None when it is not."""
    if report.level != 'reject':
        return None
    nearest = report.nearest
    meaning = MARGIN_MEANINGS.get(nearest, 'singularity')
    return (f'{meaning}: margin {nearest} = {getattr(margins, nearest):.6g} is below its '
            f'reject threshold (margins below warn: {", ".join(report.violations)})')


class KinematicsNode(Node):
    """Inverse and forward kinematics as ROS services (SI units)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **NODE_OPTIONS, **kwargs)
        values = declare_parameters(self, PARAMETERS)
        self.geometry = kinematics.load_geometry(values['geometry'])
        self.create_service(SolveIK, 'solve_ik', self.on_solve_ik)
        self.create_service(SolveFK, 'solve_fk', self.on_solve_fk)
        self.ready_message = f'geometry {self.geometry.name!r}: serving solve_ik, solve_fk'

    def on_solve_ik(self, request: SolveIK.Request,
                    response: SolveIK.Response) -> SolveIK.Response:
        """Answer an IK request in the configured working mode (all 8 on request)."""
        response.working_mode = convert.working_mode_msg(self.geometry.working_mode)
        response.joints = convert.joints_list(None)
        response.margins = convert.undefined_margins()
        try:
            pose = kinematics.Pose(request.y, request.z, request.beta)
            if request.all_modes:
                response.solutions = convert.working_mode_solutions(
                    kinematics.solve_inverse_all(self.geometry, pose))
            joints = kinematics.solve_inverse_checked(self.geometry, pose)
            response.joints = convert.joints_list(joints)
            margins = kinematics.singularity_margins(self.geometry, joints, pose)
            report = kinematics.classify(margins, self.geometry.thresholds)
            response.margins = convert.margins_msg(margins, report)
        except kinematics.KinematicsError as error:
            return self._refuse(response, 'solve_ik', request, str(error))
        reason = singularity_reason(margins, report)
        if reason is not None:
            return self._refuse(response, 'solve_ik', request, reason)
        response.success = True
        return response

    def on_solve_fk(self, request: SolveFK.Request,
                    response: SolveFK.Response) -> SolveFK.Response:
        """Answer an FK request in the configured assembly mode (all 8 on request)."""
        response.assembly_mode = convert.assembly_mode_msg(self.geometry.assembly_mode)
        response.y = response.z = response.beta = convert.NAN
        response.margins = convert.undefined_margins()
        try:
            joints = kinematics.Joints(request.y1, request.y2, request.y3)
            if request.all_modes:
                response.solutions = convert.assembly_mode_solutions(
                    kinematics.solve_forward_all(self.geometry, joints))
            pose = kinematics.solve_forward(self.geometry, joints)
            response.y, response.z, response.beta = (
                float(pose.y), float(pose.z), float(pose.beta))
            margins = kinematics.singularity_margins(self.geometry, joints, pose)
            report = kinematics.classify(margins, self.geometry.thresholds)
            response.margins = convert.margins_msg(margins, report)
        except kinematics.KinematicsError as error:
            return self._refuse(response, 'solve_fk', request, str(error))
        reason = singularity_reason(margins, report)
        if reason is not None:
            return self._refuse(response, 'solve_fk', request, reason)
        response.success = True
        return response

    def _refuse(self, response, service: str, request, reason: str):
        response.success = False
        response.message = reason
        self.get_logger().debug(f'{service} refused {request}: {reason}')
        return response


def main(args: Optional[List[str]] = None) -> int:
    """Run the kinematics node until Ctrl-C."""
    return run_nodes(lambda: [checked(KinematicsNode(), lambda node: check_overrides(
        [node], known_parameter_names(), ('named_poses.',)))], args, usage=__doc__)


if __name__ == '__main__':
    raise SystemExit(main())
