"""ROS 2 parameter files (``<node>: ros__parameters: {...}``) for the offline tools.

One reading rule for every tool, the one ``--ros-args --params-file`` applies to a node: the
``/**`` section (every node) first, then the node's own section (``name`` or ``/name``) over it;
other nodes' sections are ignored, so one file can configure the whole graph. Nested mappings
become dotted names (``vehicle: {mass: 1500}`` is ``vehicle.mass``), as ROS 2 does.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

WILDCARDS = ('/**',)


def read_parameter_document(path: str | Path) -> dict:
    """YAML file -> mapping of node names to sections; ValueError with a clear message."""
    import yaml
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ValueError(f'parameter file not found: {path}') from None
    except OSError as exc:
        raise ValueError(f'cannot read parameter file {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ValueError(f'parameter file {path} is not valid YAML: {exc}') from None
    if not isinstance(document, Mapping):
        raise ValueError(f'parameter file {path} holds no `<node>: ros__parameters:` sections')
    return dict(document)


def _flatten(tree: Mapping, prefix: str = '') -> dict:
    flat = {}
    for key, value in tree.items():
        if isinstance(value, Mapping):
            flat.update(_flatten(value, f'{prefix}{key}.'))
        else:
            flat[f'{prefix}{key}'] = value
    return flat


def node_parameters(document: Mapping | None, node_name: str, known=None) -> dict:
    """The parameters a node called ``node_name`` gets from a parameter-file document.

    With ``known`` (the names the node declares), keys of the ``/**`` section outside it are
    dropped, as a ROS 2 node ignores overrides of parameters it does not declare; the node's
    own section is kept whole, so a misspelt key there still reaches the node's checks.
    """
    merged: dict = {}
    for key in (*WILDCARDS, node_name, '/' + node_name):
        section = (document or {}).get(key)
        if section is None:
            continue
        if not isinstance(section, Mapping) or not isinstance(section.get('ros__parameters'), (Mapping, type(None))):
            raise ValueError(f'section {key!r} of the parameter file must hold a ros__parameters mapping')
        values = _flatten(section.get('ros__parameters') or {})
        if known is not None and key in WILDCARDS:
            values = {k: v for k, v in values.items() if k in known}
        merged.update(values)
    return merged


def load_node_parameters(path: str | Path, node_name: str) -> dict:
    """``node_parameters`` of a file; ValueError if no section applies to the node."""
    document = read_parameter_document(path)
    if not any(key in document for key in (*WILDCARDS, node_name, '/' + node_name)):
        raise ValueError(f'parameter file {path} has no section for {node_name} '
                         f'(sections: {", ".join(map(str, document)) or "none"}; use {node_name} or /**)')
    return node_parameters(document, node_name)
