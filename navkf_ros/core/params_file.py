"""
ROS 2 parameters files: the package's one reader, its one section rule, and its writer.

A params file maps sections to ``{ros__parameters: {...}}``. Which sections a node takes
(:func:`section_applies`) follows rcl's rule: a section is a node's fully qualified name
or a pattern of one, with ``*`` for one name token and ``**`` for any number of them;
a section without a leading ``/`` is in the root namespace. So node ``ekf_node`` in
namespace ``/`` takes ``/**``, ``/**/ekf_node``, ``ekf_node``, ``/ekf_node`` and
``/*``, and not ``/robot1/ekf_node``, which node ``ekf_node`` in ``/robot1`` takes. The
sections that apply are taken in file order, a later one winning (as rcl does); files
given one after another (``--params-file a --params-file b``) are taken in that order.
Nested mappings under ``ros__parameters`` (``qos_overrides: {...}``) are flattened to
dotted names, as ROS declares them. No rclpy: the core, the nodes, the bring-up, the
calibration overlay and the replay all read params files through this module.
"""

from __future__ import annotations

import copy
import os
from typing import Any, Dict, Iterable, List, Mapping, Optional

import yaml

#: ``{section: {parameter: value}}``, in the file's order
Params = Dict[str, Dict[str, Any]]
ROOT = '/'


class ParamsFileError(ValueError):
    """A params file that cannot be read (the message names the file and the problem)."""


def load(path: str, missing_ok: bool = True) -> Params:
    """
    Return ``{section: {parameter: value}}`` of a params file, in the file's order.

    A missing file is ``{}`` when ``missing_ok``, else an error; so is an empty one.

    Raises
    ------
    ParamsFileError
        Not YAML, not a mapping of sections, or a section without ``ros__parameters``.

    """
    if not os.path.exists(path):
        if missing_ok:
            return {}
        raise ParamsFileError(f'{path}: no such params file')
    try:
        with open(path, encoding='utf-8') as f:
            data = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as exc:
        raise ParamsFileError(f'{path}: cannot read it as YAML: {exc}') from exc
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ParamsFileError(f'{path}: not a ROS 2 params file (top level is not a mapping)')
    out: Params = {}
    for section, block in data.items():
        params = block.get('ros__parameters') if isinstance(block, dict) else None
        if not isinstance(params, dict):
            raise ParamsFileError(f'{path}: node {section!r} has no ros__parameters mapping')
        out[str(section)] = dict(params)
    return out


def _tokens(name: str) -> List[str]:
    return [t for t in name.split('/') if t]


def _match(pattern: List[str], name: List[str]) -> bool:
    if not pattern:
        return not name
    head = pattern[0]
    if head == '**':
        return any(_match(pattern[1:], name[k:]) for k in range(len(name) + 1))
    if not name:
        return False
    return (head == '*' or head == name[0]) and _match(pattern[1:], name[1:])


def fully_qualified_name(node: str, namespace: str = ROOT) -> str:
    """Return ``/<namespace>/<node>`` with single slashes (``/node`` in the root)."""
    return '/' + '/'.join(_tokens(namespace) + [node])


def section_applies(section: str, node: str, namespace: Optional[str] = ROOT) -> bool:
    """
    Tell whether the params-file section ``section`` applies to ``node`` in ``namespace``.

    ``namespace=None`` is any namespace: the section applies when it would to ``node``
    in some namespace (for a run whose namespace is not known, such as a bag's).
    """
    pattern = _tokens(section)
    if namespace is not None:
        return _match(pattern, _tokens(fully_qualified_name(node, namespace)))
    if not pattern:
        return False
    last = pattern[-1]
    return last in ('**', '*', node)


def normalize_namespace(namespace: str) -> str:
    """Return ``namespace`` as ROS writes it: ``/`` or ``/a/b`` (no trailing slash)."""
    return '/' + '/'.join(_tokens(namespace))


def own_sections(sections: Iterable[str], node: str, namespace: str = ROOT) -> List[str]:
    """
    Return the sections that name ``node`` itself and apply to it in ``namespace``.

    A section whose last token is ``node`` (``node``, ``/**/node``, ``/ns/node``), not a
    wildcard one such as ``/**`` that every node takes.
    """
    return [s for s in sections
            if _tokens(s)[-1:] == [node] and section_applies(s, node, namespace)]


def namespaced_sections(sections: Mapping[str, Mapping[str, Any]],
                        namespace: str) -> Params:
    """
    Return ``sections`` with each root-namespace node section moved into ``namespace``.

    ``node`` and ``/node`` become ``/<namespace>/node``; wildcard and namespaced sections
    (``/**``, ``/**/node``, ``/other/node``) are kept as they are. This is what the
    bring-up does to a params file for ``--namespace``, so that a file written for one
    robot in the root namespace still reaches its nodes.
    """
    ns = normalize_namespace(namespace)
    out: Params = {}
    for section, params in sections.items():
        tokens = _tokens(section)
        if ns != ROOT and len(tokens) == 1 and '*' not in tokens[0]:
            section = fully_qualified_name(tokens[0], ns)
        out.setdefault(section, {}).update(copy.deepcopy(dict(params)))
    return out


def _flatten(params: Mapping[str, Any], prefix: str = '') -> Dict[str, Any]:
    out: Dict[str, Any] = {}
    for key, value in params.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def node_parameters(sections: Mapping[str, Mapping[str, Any]], node: str,
                    namespace: Optional[str] = ROOT) -> Dict[str, Any]:
    """Return the values ``node`` takes from one file's sections (later sections win)."""
    values: Dict[str, Any] = {}
    for section, params in sections.items():
        if section_applies(section, node, namespace):
            values.update(_flatten(params))
    return values


def read_parameters(paths: Iterable[str], node: str, namespace: Optional[str] = ROOT,
                    defaults: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """Return the values ``node`` gets from params files given in order (later files win)."""
    values: Dict[str, Any] = dict(defaults or {})
    for path in paths:
        values.update(node_parameters(load(path, missing_ok=False), node, namespace))
    return values


def with_overrides(sections: Mapping[str, Mapping[str, Any]],
                   overrides: Mapping[str, Mapping[str, Any]]) -> Params:
    """
    Return a copy of ``sections`` with ``overrides`` (``{section: {parameter: value}}``) set.

    A section that is not in the file yet is added at its end, so that it wins over every
    section before it.
    """
    out: Params = {s: dict(p) for s, p in copy.deepcopy(dict(sections)).items()}
    for section, values in overrides.items():
        out.setdefault(section, {}).update(values)
    return out


def dumps(sections: Mapping[str, Mapping[str, Any]], header: str = '') -> str:
    """Return the params-file text of ``sections`` (in their order) after ``header``."""
    data = {s: {'ros__parameters': dict(p)} for s, p in sections.items()}
    return header + yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


def write_with_overrides(base_file: str, out_file: str,
                         overrides: Mapping[str, Mapping[str, Any]]) -> str:
    """Write ``base_file`` with ``overrides`` set (:func:`with_overrides`) to ``out_file``."""
    text = dumps(with_overrides(load(base_file, missing_ok=False), overrides))
    with open(out_file, 'w', encoding='utf-8') as f:
        f.write(text)
    return out_file
