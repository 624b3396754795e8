"""Sweep keys and sweep points of ``batch --sweep KEY=V1,V2,...``.

A key says where its values go:

- ``particles`` and ``seed``: the ``--particles`` and ``--seed`` of ``offline``;
- ``NODE.NAME``, NODE one of ``estimator_node``, ``classifier_node``, ``fusion_node`` and NAME a
  parameter that node's core declares, dotted for nested ones exactly as ``friction_io.params``
  flattens a parameter file: ``classifier_node.clutter_probability``, ``fusion_node.innovation_gate``,
  ``estimator_node.vehicle.mass``. The value is set in that node's section of the parameter file,
  over ``--params`` (and over its ``/**`` section, as a node's own section always is).

Values are YAML scalars (``0.01``, ``true``, ``uniform``) or flow lists (``[1.1,0.7,0.3,0.1]``;
commas inside brackets do not split values). Several ``--sweep`` options make the grid of every
combination, the first key outermost.
"""
from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass, field
from typing import Mapping

COMMAND_LINE_KEYS = ('particles', 'seed')
NODES = ('estimator_node', 'classifier_node', 'fusion_node')


def node_parameter_names() -> dict[str, set]:
    """The parameter names each node's core declares (what a sweep key may address)."""
    from dataclasses import fields

    from road_classifier.params import ALL_KEYS
    from vehicle_dynamics_estimator.params import PARAMETERS

    from ..fusion import FusionParameters
    return {'estimator_node': set(PARAMETERS), 'classifier_node': set(ALL_KEYS),
            'fusion_node': {f.name for f in fields(FusionParameters)}}


@dataclass(frozen=True)
class Setting:
    """One value of one key: ``text`` as typed (it names the output directory), ``value`` parsed."""
    key: str
    text: str
    value: object = field(compare=False)   # follows from text; may be a list (unhashable)

    @property
    def label(self) -> str:
        return f'{self.key}={self.text}'


@dataclass(frozen=True)
class Sweep:
    key: str
    settings: tuple


def split_values(text: str) -> list[str]:
    """``a,[b,c],d`` -> ``['a', '[b,c]', 'd']``: commas split at bracket depth 0 only."""
    values, depth, current = [], 0, ''
    for char in text:
        if char in '[{':
            depth += 1
        elif char in ']}':
            depth -= 1
        if char == ',' and depth == 0:
            values.append(current)
            current = ''
        else:
            current += char
    values.append(current)
    return [v.strip() for v in values]


def check_key(key: str, names: Mapping[str, set] | None = None) -> None:
    """ValueError with the reason and the accepted forms if ``key`` addresses no parameter."""
    if key in COMMAND_LINE_KEYS:
        return
    node, _, name = key.partition('.')
    if node not in NODES or not name:
        raise ValueError(f'unknown sweep key {key!r}: use particles, seed or NODE.PARAMETER with NODE one of '
                         f'{", ".join(NODES)} (e.g. classifier_node.clutter_probability)')
    names = names or node_parameter_names()
    if name not in names[node]:
        close = sorted(n for n in names[node] if name.split('.')[-1] in n or n in name)[:5]
        hint = f' (similar: {", ".join(close)})' if close else ''
        raise ValueError(f'unknown sweep key {key!r}: {node} has no parameter {name!r}{hint}')


def parse_value(key: str, text: str):
    import yaml
    if not text:
        raise ValueError(f'sweep {key}: empty value')
    if '/' in text or text in ('.', '..'):
        raise ValueError(f'sweep {key}: value {text!r} cannot name an output directory (no "/")')
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        raise ValueError(f'sweep {key}: value {text!r} is not a YAML scalar or list') from None
    if key in COMMAND_LINE_KEYS:
        minimum = 1 if key == 'particles' else 0
        if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
            raise ValueError(f'sweep {key}: value {text!r} must be an integer >= {minimum}')
    return value


def parse_sweep(text: str, names: Mapping[str, set] | None = None) -> Sweep:
    """``KEY=V1,V2,...`` -> :class:`Sweep`; ValueError (one line) for a bad key or value."""
    key, equals, values = text.partition('=')
    key = key.strip()
    if not equals or not key:
        raise ValueError(f'sweep {text!r}: expected KEY=V1,V2,...')
    check_key(key, names)
    texts = split_values(values)
    if len(set(texts)) != len(texts):
        raise ValueError(f'sweep {key}: a value is repeated')
    return Sweep(key, tuple(Setting(key, t, parse_value(key, t)) for t in texts))


def grid(sweeps: list[Sweep]) -> list[tuple]:
    """Every combination of the sweeps' settings (one empty point without sweeps)."""
    keys = [s.key for s in sweeps]
    if len(set(keys)) != len(keys):
        raise ValueError('a sweep key is given twice')
    return [tuple(point) for point in itertools.product(*(s.settings for s in sweeps))]


def point_label(point: tuple) -> str:
    """``KEY=V[,KEY=V...]``; '' for the point of a run without sweeps."""
    return ','.join(s.label for s in point)


def _remove(tree: dict, dotted: str) -> None:
    """Drop ``dotted`` from a ros__parameters mapping, whether written flat or nested."""
    tree.pop(dotted, None)
    head, _, rest = dotted.partition('.')
    if rest and isinstance(tree.get(head), dict):
        _remove(tree[head], rest)


def apply_point(document: Mapping, point: tuple, seed: int | None, particles: int | None):
    """(parameter document, seed, particles) of one sweep point over the base ones."""
    document = copy.deepcopy(dict(document))
    for setting in point:
        if setting.key == 'seed':
            seed = setting.value
        elif setting.key == 'particles':
            particles = setting.value
        else:
            node, _, name = setting.key.partition('.')
            # the node's section wins over /**; of its two spellings '/node' is read last
            for section_name in (node, '/' + node):
                section = document.get(section_name)
                if isinstance(section, dict) and isinstance(section.get('ros__parameters'), dict):
                    _remove(section['ros__parameters'], name)
            section = document.setdefault(node, {})
            if not isinstance(section, dict):
                raise ValueError(f'section {node!r} of the parameter file must hold a ros__parameters mapping')
            if not isinstance(section.get('ros__parameters'), dict):
                section['ros__parameters'] = {}
            section['ros__parameters'][name] = setting.value
    return document, seed, particles
