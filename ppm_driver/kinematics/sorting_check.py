"""Section 6's sorting task checked on a geometry (default: the Table 3 sorting cells).

The task: pick at beta = 0 from the conveyor, drop at beta = +/-45 deg to either side, anywhere
along the cell's y range, without crossing a singularity (every margin above its reject
threshold, in the configured modes, sin(theta) >= 1/5 as Eq. (22) demands). Checked:

1. ``theta``: Section 6's criterion alone. theta (angle E-F-C3) depends on beta and the C3
   branch w only, so it is swept over beta in [-45, +45] deg.
2. ``tilts``: each tilt of the paper's task (0, +45, -45 deg) at its best height z, and the
   range of tilts usable at some height. A tilt that is not usable gets the reason from the
   loop-closure budget: the legs allow ``zc3 - z`` only inside ``budget`` (from l5, l4, 2 l2,
   the height of B3 against B1, B2 and the configured signs m, n), while the tilt needs
   ``l7 sin(beta) + w sqrt(...)``.
3. ``named_task``: the shipped poses, moving in straight lines in (z, beta) from pick to
   chute_left and chute_right at every y of the cell's range (the y over which all sliders
   stay inside their strokes during the whole task), and in straight lines in (y, z, beta)
   from pick to every destination of the geometry; the smallest margins met.

Nothing is assumed from the paper: run_sorting_check reports what the equations give.
"""

import math
from typing import TYPE_CHECKING, Any, Dict, List, Tuple

import numpy as np

from ppm_driver.kinematics.errors import InvalidInputError
from ppm_driver.kinematics.types import ANGLE_FIELDS, MARGIN_FIELDS
from ppm_driver.kinematics.workspace import evaluate_poses, LEVEL_WARN, workspace_extent

if TYPE_CHECKING:  # pragma: no cover
    from ppm_driver.kinematics.geometry import Geometry

PAPER_TILT = math.pi / 4          # [rad] the paper's drop angle, +/-45 deg
THETA_MIN = math.asin(0.2)        # [rad] Eq. (22): sin(theta) >= 1/5, theta >= 0.2014 rad
#: The geometries `ppm-kinematics sorting-check` reports without --geometry.
SORTING_GEOMETRIES = ('sorting_cell', 'sorting_cell_as_printed')
BETA_SAMPLES = 721                # beta grid over [-pi/2, pi/2] (0.25 deg)
Z_SAMPLES = 301                   # z grid over the configured side of l1
PATH_STEPS = 101                  # samples along each pick -> chute segment
Y_SAMPLES = 21                    # samples over the cell's y range
LEVELS = ('ok', 'warn', 'reject', 'unreachable')


def _c3_offset(geometry: 'Geometry', beta: np.ndarray) -> np.ndarray:
    """Return zc3 - z [m] (Eq. (17), configured w); NaN where C3F cannot reach x = -a."""
    k = geometry.constants
    root = k.l6sq - (k.two_a - k.l7 * np.cos(beta)) ** 2
    with np.errstate(invalid='ignore'):
        return k.l7 * np.sin(beta) + k.w * np.sqrt(root)


def _theta_margin(geometry: 'Geometry', beta: np.ndarray) -> np.ndarray:
    """Return the distance [rad] of theta from 0 and pi for each beta (configured w)."""
    k = geometry.constants
    cb, sb = np.cos(beta), np.sin(beta)
    fe_x, fe_z = k.l7 * cb, -k.l7 * sb
    fc_x, fc_z = -(k.two_a - k.l7 * cb), _c3_offset(geometry, beta) - k.l7 * sb
    theta = np.arctan2(np.abs(fe_x * fc_z - fe_z * fc_x), fe_x * fc_x + fe_z * fc_z)
    return np.minimum(theta, np.pi - theta)


def c3_budget(geometry: 'Geometry') -> Tuple[float, float]:
    """Return the open interval [m] of ``zc3 - z`` that the legs allow in the configured modes.

    ``z - l1`` lies between 0 and ``m min(l4, 2 l2)`` (chain A and leg B2C2), ``zc3 - h3``
    between 0 and ``n l5`` (leg B3C3, B3 at height h3): ``zc3 - z = (zc3 - h3) - (z - l1) +
    (h3 - l1)`` is bounded by both.
    """
    k = geometry.constants
    reach = min(k.l4, k.two_l2)
    z_side = sorted((0.0, k.m * reach))
    c3_side = sorted((0.0, k.n * k.l5))
    offset = k.b3_height - k.l1
    return c3_side[0] - z_side[1] + offset, c3_side[1] - z_side[0] + offset


def _mm(value: float) -> float:
    return round(1e3 * value, 3)


def _tilt_report(geometry: 'Geometry', beta: float, y: float) -> Dict[str, Any]:
    """Best height for one tilt: the z maximising the smallest margin ratio."""
    (_, _), (z_low, z_high) = workspace_extent(geometry)
    zs = np.linspace(z_low, z_high, Z_SAMPLES)
    poses = np.column_stack([np.full(Z_SAMPLES, y), zs, np.full(Z_SAMPLES, beta)])
    evaluation = evaluate_poses(geometry, poses)
    needed = float(_c3_offset(geometry, np.array([beta]))[0])
    budget = c3_budget(geometry)
    report: Dict[str, Any] = {'beta_rad': beta, 'beta_deg': math.degrees(beta),
                              'needed_zc3_minus_z_mm': None if math.isnan(needed)
                              else _mm(needed),
                              'budget_zc3_minus_z_mm': [_mm(budget[0]), _mm(budget[1])]}
    usable = evaluation.usable
    report['usable'] = bool(usable.any())
    if report['usable']:
        ratios = np.where(usable, evaluation.ratio, -np.inf)
        ties = np.flatnonzero(ratios >= ratios.max() - 1e-9)
        best = int(ties[len(ties) // 2])        # the middle of equally good heights
        report.update(usable_z_mm=[_mm(zs[usable].min()), _mm(zs[usable].max())],
                      best_z_mm=_mm(zs[best]), ratio=float(evaluation.ratio[best]),
                      nearest=MARGIN_FIELDS[int(evaluation.nearest[best])],
                      level=LEVELS[int(evaluation.level[best])])
    elif math.isnan(needed):
        report['reason'] = ('Eq. (17): link C3F = l6 cannot reach the rail plane x = -a at '
                            'this tilt')
    elif not budget[0] < needed < budget[1]:
        report['reason'] = (
            f'needs zc3 - z = {_mm(needed):.1f} mm but the legs allow only '
            f'{_mm(budget[0]):.1f} < zc3 - z < {_mm(budget[1]):.1f} mm in the configured modes '
            '(to get there C3 would have to pass the level of B3, leg B3C3 horizontal, the '
            'parallel singularity parallel_leg3 where the assembly mode n changes, or E the '
            'level of B2)')
    else:
        reached = evaluation.level < 3
        if reached.any():
            index = int(np.flatnonzero(reached)[np.argmax(evaluation.ratio[reached])])
            report['reason'] = (f'every height is below a reject threshold; best ratio '
                                f'{evaluation.ratio[index]:.3g} at z = {_mm(zs[index])} mm '
                                f'({MARGIN_FIELDS[int(evaluation.nearest[index])]})')
        else:
            report['reason'] = 'no height reaches this tilt in the configured modes'
    return report


def _usable_tilt_range(geometry: 'Geometry', y: float) -> Tuple[float, float]:
    """Return the contiguous tilt range [rad] around 0 usable at some height."""
    (_, _), (z_low, z_high) = workspace_extent(geometry)
    betas = np.linspace(-math.pi / 2, math.pi / 2, BETA_SAMPLES)
    zs = np.linspace(z_low, z_high, Z_SAMPLES // 2)
    grid_b, grid_z = np.meshgrid(betas, zs)
    poses = np.column_stack([np.full(grid_b.size, y), grid_z.ravel(), grid_b.ravel()])
    usable = evaluate_poses(geometry, poses).usable.reshape(grid_b.shape).any(axis=0)
    centre = BETA_SAMPLES // 2
    if not usable[centre]:
        return math.nan, math.nan
    low = centre
    while low > 0 and usable[low - 1]:
        low -= 1
    high = centre
    while high < BETA_SAMPLES - 1 and usable[high + 1]:
        high += 1
    return float(betas[low]), float(betas[high])


def _task_poses(geometry: 'Geometry') -> Tuple[List[str], np.ndarray]:
    """Return labels and poses (y = 0) along pick -> chute_left and pick -> chute_right."""
    pick = geometry.named_poses['pick']
    labels, rows = [], []
    for chute in ('chute_left', 'chute_right'):
        target = geometry.named_poses[chute]
        for s in np.linspace(0.0, 1.0, PATH_STEPS):
            labels.append(chute)
            rows.append((0.0, pick.z + s * (target.z - pick.z),
                         pick.beta + s * (target.beta - pick.beta)))
    return labels, np.array(rows)


def _named_task_report(geometry: 'Geometry') -> Dict[str, Any]:
    """Sweep the shipped task over the y range where every slider stays in its stroke."""
    labels, path = _task_poses(geometry)
    evaluation = evaluate_poses(geometry, path)
    report: Dict[str, Any] = {'path': 'straight lines in (z, beta) from pick to each chute'}
    if not evaluation.usable.all():
        bad = int(np.flatnonzero(~evaluation.usable)[0])
        report.update(singularity_free=False, y_range_mm=None, reason=(
            f'pick -> {labels[bad]} leaves the usable workspace at z = '
            f'{_mm(path[bad, 1])} mm, beta = {path[bad, 2]:.4f} rad '
            f'({LEVELS[int(evaluation.level[bad])]})'))
        return report
    # All sliders move with y one for one (Eqs. (14)-(16)): the joints at y are joints(0) + y.
    offsets = evaluation.joints - path[:, :1]
    stroke = geometry.thresholds.warn.stroke
    lower = np.array([limit[0] for limit in geometry.joint_limits]) + stroke
    upper = np.array([limit[1] for limit in geometry.joint_limits]) - stroke
    y_low = float(np.max(lower - offsets))
    y_high = float(np.min(upper - offsets))
    if not y_low < y_high:
        report.update(singularity_free=False, y_range_mm=None,
                      reason='no y keeps every slider inside its stroke for the whole task')
        return report
    ys = np.linspace(y_low, y_high, Y_SAMPLES)
    sweep = np.repeat(path, Y_SAMPLES, axis=0)
    sweep[:, 0] = np.tile(ys, len(path))
    swept = evaluate_poses(geometry, sweep)
    smallest = {}
    for name in MARGIN_FIELDS:
        value = float(np.min(swept.margins[name]))
        smallest[name] = value if name in ANGLE_FIELDS else _mm(value)
    worst = int(np.max(swept.level))
    index = int(np.nanargmin(swept.ratio))
    report.update(singularity_free=bool(worst <= LEVEL_WARN), worst_level=LEVELS[worst],
                  y_range_mm=[_mm(y_low), _mm(y_high)],
                  smallest_margins=smallest, smallest_ratio=float(swept.ratio[index]),
                  nearest=MARGIN_FIELDS[int(swept.nearest[index])],
                  poses={name: {'y_mm': _mm(pose.y), 'z_mm': _mm(pose.z), 'beta_rad': pose.beta,
                                'beta_deg': round(math.degrees(pose.beta), 3)}
                         for name, pose in geometry.named_poses.items()})
    return report


def _destinations_report(geometry: 'Geometry') -> List[Dict[str, Any]]:
    """Straight lines in (y, z, beta) from pick to each destination: the worst level met."""
    pick = geometry.named_poses['pick'].as_array()
    steps = np.linspace(0.0, 1.0, PATH_STEPS)[:, None]
    entries = []
    for name in geometry.destinations:
        target = geometry.named_poses[name].as_array()
        evaluation = evaluate_poses(geometry, pick + steps * (target - pick))
        worst = int(np.max(evaluation.level))
        entry: Dict[str, Any] = {'name': name, 'usable': bool(worst <= LEVEL_WARN),
                                 'worst_level': LEVELS[worst]}
        if entry['usable']:
            index = int(np.nanargmin(evaluation.ratio))
            entry.update(smallest_ratio=float(evaluation.ratio[index]),
                         nearest=MARGIN_FIELDS[int(evaluation.nearest[index])])
        entries.append(entry)
    return entries


def run_sorting_check(geometry: 'Geometry', tilt: float = PAPER_TILT) -> Dict[str, Any]:
    """Run the three checks of the module docstring; return a JSON-ready report."""
    if not (math.isfinite(tilt) and 0.0 < tilt < math.pi / 2):
        raise InvalidInputError(f'tilt must be in (0, pi/2) rad, got {tilt!r}')
    k = geometry.constants
    betas = np.linspace(-tilt, tilt, 2001)
    theta = _theta_margin(geometry, betas)
    reachable = ~np.isnan(theta)
    theta_min_index = int(np.nanargmin(theta)) if reachable.any() else 0
    theta_report = {
        'range_deg': [-math.degrees(tilt), math.degrees(tilt)], 'w': k.w,
        'c3f_reaches_whole_range': bool(reachable.all()),
        'min_theta_margin_rad': float(theta[theta_min_index]) if reachable.any() else None,
        'at_beta_deg': float(np.degrees(betas[theta_min_index])),
        'required_rad': THETA_MIN,
        'holds': bool(reachable.all() and np.nanmin(theta) >= THETA_MIN)}
    (y_low, y_high), _ = workspace_extent(geometry)
    y_mid = 0.5 * (y_low + y_high)
    tilts = [_tilt_report(geometry, beta, y_mid) for beta in (0.0, tilt, -tilt)]
    budget = c3_budget(geometry)
    needed = _c3_offset(geometry, betas)
    budget_report: Dict[str, Any] = {
        'allowed_zc3_minus_z_mm': [_mm(budget[0]), _mm(budget[1])]}
    if reachable.all():
        need_low, need_high = float(needed.min()), float(needed.max())
        budget_report['needed_zc3_minus_z_mm'] = [_mm(need_low), _mm(need_high)]
        budget_report['fits'] = bool(budget[0] < need_low and need_high < budget[1])
        shift = (need_high - budget[1], need_low - budget[0])
        budget_report['fitting_shift_of_b3_mm'] = (
            [_mm(shift[0]), _mm(shift[1])] if shift[0] < shift[1] else None)
    low, high = _usable_tilt_range(geometry, y_mid)
    named = _named_task_report(geometry)
    named['destinations'] = _destinations_report(geometry)
    if not all(entry['usable'] for entry in named['destinations']):
        named['singularity_free'] = False
    paper_task_ok = theta_report['holds'] and all(entry['usable'] for entry in tilts)
    links = {name: _mm(getattr(geometry, name))
             for name in ('a', 'l1', 'l2', 'l3', 'l4', 'l5', 'l6', 'l7', 'b3_height')}
    return {
        'geometry': geometry.name,
        'links_mm': links,
        'modes': {'assembly': geometry.assembly_mode.as_dict(),
                  'working': geometry.working_mode.as_dict()},
        'theta': theta_report,
        'tilts': tilts,
        'c3_budget': budget_report,
        'usable_tilt_range_deg': [math.degrees(low), math.degrees(high)],
        'paper_task_singularity_free': bool(paper_task_ok),
        'named_task': named,
        'verdict': _verdict(theta_report, tilts, named, paper_task_ok, (low, high)),
    }


def _verdict(theta: Dict[str, Any], tilts: List[Dict[str, Any]], named: Dict[str, Any],
             paper_task_ok: bool, tilt_range: Tuple[float, float]) -> str:
    lines = []
    lines.append('sin(theta) >= 1/5 over the tilt range: '
                 + ('holds' if theta['holds'] else 'does NOT hold'))
    if paper_task_ok:
        lines.append('the +/-45 deg task is singularity-free in the configured modes')
    else:
        failed = [f"{entry['beta_deg']:+.1f} deg" for entry in tilts if not entry['usable']]
        lines.append('the +/-45 deg task is NOT singularity-free in the configured modes '
                     f"(not usable: {', '.join(failed) or 'theta'}); usable tilts "
                     f'{math.degrees(tilt_range[0]):+.1f} .. {math.degrees(tilt_range[1]):+.1f} '
                     'deg')
    lines.append('shipped named-pose task: ' + (
        'singularity-free' if named.get('singularity_free') else
        'NOT singularity-free' + (f" ({named['reason']})" if 'reason' in named else '')))
    return '; '.join(lines)


def format_report(report: Dict[str, Any]) -> str:
    """Return the report as readable text."""
    out = [f"Sorting-cell check (Section 6) of geometry {report['geometry']!r}",
           '  links [mm]: ' + ', '.join(f'{k}={v:g}' for k, v in report['links_mm'].items()),
           f"  modes: assembly {report['modes']['assembly']}, "
           f"working {report['modes']['working']}"]
    theta = report['theta']
    out.append(f"1. theta (angle E-F-C3) over beta {theta['range_deg'][0]:+.0f}..."
               f"{theta['range_deg'][1]:+.0f} deg, w = {theta['w']:+d}:")
    if theta['min_theta_margin_rad'] is None:
        out.append('   link C3F cannot reach x = -a anywhere in the range')
    else:
        out.append(f"   smallest margin {theta['min_theta_margin_rad']:.4f} rad at beta = "
                   f"{theta['at_beta_deg']:+.2f} deg; required >= {theta['required_rad']:.4f} "
                   "rad (Eq. (22), sin(theta) >= 1/5): "
                   + ('HOLDS' if theta['holds'] else 'FAILS'))
    out.append('2. the paper\'s task, each tilt at its best height z (y in the middle):')
    for entry in report['tilts']:
        head = f"   beta = {entry['beta_deg']:+6.1f} deg: "
        if entry['usable']:
            out.append(head + f"usable for z in {entry['usable_z_mm'][0]:.1f} .. "
                       f"{entry['usable_z_mm'][1]:.1f} mm; at z = {entry['best_z_mm']:.1f} mm "
                       f"smallest ratio {entry['ratio']:.3g} ({entry['nearest']}, "
                       f"{entry['level']})")
        else:
            out.append(head + 'NOT usable: ' + entry['reason'])
    budget = report['c3_budget']
    if 'needed_zc3_minus_z_mm' in budget:
        low, high = budget['needed_zc3_minus_z_mm']
        allowed = budget['allowed_zc3_minus_z_mm']
        out.append(f'   over the whole tilt range the task needs zc3 - z in {low:.1f} .. '
                   f'{high:.1f} mm; the legs allow {allowed[0]:.1f} .. {allowed[1]:.1f} mm: '
                   + ('fits' if budget['fits'] else 'does NOT fit'))
        shift = budget['fitting_shift_of_b3_mm']
        if not budget['fits'] and shift:
            out.append(f'   it would fit with B3 moved by {shift[0]:+.1f} .. {shift[1]:+.1f} mm '
                       'in z from where it is (negative: lower; margins not counted)')
    low, high = report['usable_tilt_range_deg']
    out.append(f'   usable tilt range at some height: {low:+.2f} .. {high:+.2f} deg')
    out.append('   paper task (+/-45 deg) singularity-free: '
               + ('YES' if report['paper_task_singularity_free'] else 'NO'))
    named = report['named_task']
    out.append('3. shipped named poses, ' + named['path'] + ':')
    if 'poses' in named:
        for name, pose in named['poses'].items():
            out.append(f"   {name:14s} y = {pose['y_mm']:8.1f} mm  z = {pose['z_mm']:7.1f} mm  "
                       f"beta = {pose['beta_rad']:+.4f} rad ({pose['beta_deg']:+.1f} deg)")
    if named.get('y_range_mm'):
        out.append('   y range (sliders clear of the stroke warn band): '
                   f"{named['y_range_mm'][0]:.1f} .. {named['y_range_mm'][1]:.1f} mm")
        out.append('   smallest margins: ' + ', '.join(
            f'{k}={v:.4g}' + (' rad' if k in ANGLE_FIELDS else ' mm')
            for k, v in named['smallest_margins'].items()))
        out.append(f"   smallest ratio {named['smallest_ratio']:.3g} ({named['nearest']}), "
                   f"worst level {named['worst_level']}")
    if 'reason' in named:
        out.append('   ' + named['reason'])
    for entry in named['destinations']:
        head = f"   pick -> {entry['name']} (straight in y, z, beta): "
        out.append(head + (f"{entry['worst_level']}, smallest ratio "
                           f"{entry['smallest_ratio']:.3g} ({entry['nearest']})"
                           if entry['usable'] else f"NOT usable ({entry['worst_level']})"))
    out.append('Verdict: ' + report['verdict'])
    return '\n'.join(out)
