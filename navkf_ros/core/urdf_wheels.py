"""
A differential drive's wheels read from its URDF: joint names, wheel radius, separation.

Pure (``xml.etree``, no rclpy), used by ``navkf_replay`` on a bag's ``/robot_description``
(the expanded URDF ``robot_state_publisher`` publishes). :func:`wheels_from_urdf` takes
the ``continuous`` joints: two of them, or the two whose names say ``left`` and
``right``; left and right by name, else by the side of the origin (+y is left, REP 103).
The radius is the cylinder (or sphere) of the wheel link's collision, else visual,
geometry; the separation the distance between the two joints' origins across the robot
(their y difference, both children of the same link). What cannot be found is None, with
the reason in ``problems``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Tuple
import xml.etree.ElementTree as ET


@dataclass
class UrdfWheels:
    """What a URDF says about the drive wheels (None: not found, see ``problems``)."""

    left_joint: Optional[str] = None
    right_joint: Optional[str] = None
    radius_m: Optional[float] = None
    separation_m: Optional[float] = None
    problems: List[str] = field(default_factory=list)


def _xyz(joint: ET.Element) -> Tuple[float, float, float]:
    origin = joint.find('origin')
    if origin is None:
        return 0.0, 0.0, 0.0
    cells = (origin.get('xyz') or '0 0 0').split()
    return float(cells[0]), float(cells[1]), float(cells[2])


def _link_radius(links: Dict[str, ET.Element], name: str) -> Optional[float]:
    link = links.get(name)
    if link is None:
        return None
    for tag in ('collision', 'visual'):
        for part in link.findall(tag):
            for shape in ('cylinder', 'sphere'):
                geo = part.find(f'geometry/{shape}')
                if geo is not None and geo.get('radius'):
                    return float(geo.get('radius'))
    return None


def _sided(joints: List[ET.Element]) -> Optional[Tuple[ET.Element, ET.Element]]:
    left = [j for j in joints if 'left' in j.get('name', '').lower()]
    right = [j for j in joints if 'right' in j.get('name', '').lower()]
    if len(left) == 1 and len(right) == 1 and left[0] is not right[0]:
        return left[0], right[0]
    return None


def wheels_from_urdf(text: str) -> UrdfWheels:
    """Return the drive wheels of a URDF text (see the module docstring)."""
    out = UrdfWheels()
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        out.problems.append(f'not a readable URDF: {exc}')
        return out
    links = {link.get('name'): link for link in root.iter('link')}
    continuous = [j for j in root.iter('joint') if j.get('type') == 'continuous']
    pair = _sided(continuous)
    if pair is None and len(continuous) == 2:
        a, b = continuous
        if _xyz(a)[1] != _xyz(b)[1]:
            pair = (a, b) if _xyz(a)[1] > _xyz(b)[1] else (b, a)
    if pair is None:
        names = [j.get('name') for j in continuous]
        out.problems.append(f'no unambiguous pair of wheel joints among the continuous '
                            f'joints {names}')
        return out
    left, right = pair
    out.left_joint, out.right_joint = left.get('name'), right.get('name')
    radii = [_link_radius(links, j.find('child').get('link'))
             for j in pair if j.find('child') is not None]
    if len(radii) == 2 and None not in radii:
        if abs(radii[0] - radii[1]) <= 1e-6:
            out.radius_m = radii[0]
        else:
            out.problems.append(f'the wheel links have different radii {radii}')
    else:
        out.problems.append('no cylinder or sphere geometry with a radius on the wheel links')
    parents = {j.find('parent').get('link') if j.find('parent') is not None else None
               for j in pair}
    separation = abs(_xyz(left)[1] - _xyz(right)[1])
    if len(parents) == 1 and separation > 0.0:
        out.separation_m = separation
    else:
        out.problems.append('the wheel joints are not children of one link at two sides')
    return out
