"""
The calibration overlay: a ROS 2 parameters file written after ``robot.yaml``.

Every ``navkf_setup`` command ends by merging what it found into one file
(``calibration.yaml`` by default) in the ROS 2 params-file layout: ``/**`` for values
every node reads (the geometry), and per-node blocks (``ekf_node``, ``gyro_driver``,
``motor_bridge``). Merging keeps every value already in the file that this run did not
measure, so the commands can run in any order; a value this run measured replaces the
old one, and the file's previous content is kept next to it as ``<file>.bak``. A file
that is not a params file is an error and is left as it is. Nodes take the overlay
after ``robot.yaml`` (``--params-file robot.yaml --params-file calibration.yaml``): the
later file wins.

:func:`navkf_ros.core.params_file.read_parameters` reads the values in force from params
files in that order (the package's one params-file reader and section rule).
"""

from __future__ import annotations

import copy
import math
import os
import tempfile
from typing import Any, Mapping

from navkf_ros.core.params_file import dumps, load, Params, ParamsFileError

HEADER = ('# navkf_setup calibration overlay: pass it after robot.yaml\n'
          '#   --ros-args --params-file robot.yaml --params-file calibration.yaml\n')


class OverlayError(ParamsFileError):
    """A params file that cannot be merged (the message names the file)."""


def merge(base: Mapping[str, Mapping[str, Any]],
          update: Mapping[str, Mapping[str, Any]]) -> Params:
    """Return ``base`` with every value of ``update`` set (node by node, key by key)."""
    out: Params = {node: dict(params) for node, params in copy.deepcopy(dict(base)).items()}
    for node, params in update.items():
        for key, value in params.items():
            if isinstance(value, float) and not math.isfinite(value):
                raise OverlayError(f'{node} {key}: refusing to write {value!r}')
            out.setdefault(node, {})[key] = value
    return out


def dump(params: Mapping[str, Mapping[str, Any]], comment: str = '') -> str:
    """Return the params-file text: ``/**`` first, then the nodes in name order."""
    nodes = sorted(params, key=lambda n: (n != '/**', n))
    header = HEADER + ''.join(f'# {line}\n' for line in comment.splitlines())
    return dumps({n: dict(sorted(params[n].items())) for n in nodes}, header)


def write_overlay(path: str, update: Mapping[str, Mapping[str, Any]],
                  comment: str = '') -> Params:
    """
    Merge ``update`` into the overlay at ``path`` (created if missing); return the result.

    The write is atomic (a temporary file renamed over the old one); the old file is kept
    as ``<path>.bak``. Raises :class:`~navkf_ros.core.params_file.ParamsFileError` on a
    file that is not a params file, :class:`OverlayError` on a value it cannot write.
    """
    current = load(path)
    merged = merge(current, update)
    text = dump(merged, comment)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix='.calibration.', suffix='.yaml', dir=folder)
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as f:
            f.write(text)
        if os.path.exists(path):
            with open(path, 'rb') as old, open(path + '.bak', 'wb') as bak:
                bak.write(old.read())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return merged
