"""Retraining a kept road model: ``road_classifier train [CALIB_BAG] --model SAVED.yaml``.

The start is any classifier parameter file: one saved on line with its born types
(model_file.py: ``new_1``, ... as ordinary types) or one ``train`` wrote. What comes out:

- **Types.** Label k of the calibration bag is type k of the saved model's ``type_names`` (a born
  type keeps the id it was given on line, T + 1, ...); a label beyond them is a new type, named
  by ``--type-names`` (which then lists the saved names first, unchanged, and the new ones after).
  The output lists the saved types in their order, then the new ones.
- **Regions.** A type the bag labels is fitted from the bag's data as ``train`` fits it
  (``--components`` K); a saved type the bag does not label keeps the saved components
  (weights, means, covariances) exactly.
- **Derived settings** (``train.fit_road_model`` with ``kept``): the measurement volume is the box
  of every type's region, the kept ones included; initial_mean_variance and process_noise come
  from the types the bag measures; the clutter probability from the bag's labelled clutter.
  The saved file's other settings (particles, noise model unless ``--noise-model``, births,
  prior, ...) are kept.
- **Fusion.** A type the saved file's ``fusion_node`` section names keeps its prior mu and
  variance there (for a file saved by ``offline --save-model``: the fusion's learnt mu) and its
  process noise if given; any other type gets train's prior by name (``train.fusion_section``).
- **Renames** (``--rename new_1=slush,...``) apply to both sections at the end; the saved fusion
  rows are looked up under the old names.

Without a bag the saved model is written again as it is, renamed and with a complete fusion
section (a saved file whose fusion section lacks process noise gets train's).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .train import clutter_probability, fit_road_model, fusion_section

FUSION_ROWS = ('prior_mu', 'prior_mu_variance', 'process_noise')


@dataclass
class SavedModel:
    path: Path
    params: dict                                   # validated classifier parameters
    fusion: dict = field(default_factory=dict)     # type name -> {row key: value} of its fusion_node section

    @property
    def type_names(self) -> list:
        return list(self.params['type_names'])

    def regions(self, type_id: int) -> tuple:
        """(weights, means, covariances) of the saved components of ``type_id``."""
        take = self.params['component_type'] == type_id
        return (self.params['component_weight'][take], self.params['region_means'][take],
                self.params['region_covariances'][take])


def load_saved(path) -> SavedModel:
    """The classifier parameters and fusion rows of a parameter file; ValueError if it is not a
    classifier parameter file with a road model, or its fusion section is inconsistent."""
    from friction_io.params import node_parameters, read_parameter_document

    from .params import load_params
    params = load_params(path)
    # what a fusion node would read from the file (its own section over /**)
    values = node_parameters(read_parameter_document(path), 'fusion_node')
    fusion = {}
    if values:
        names = values.get('type_names')
        if not isinstance(names, list):
            raise ValueError(f'{path}: fusion_node section without a type_names list')
        for key in FUSION_ROWS:
            if key in values and (not isinstance(values[key], list) or len(values[key]) != len(names)):
                raise ValueError(f'{path}: fusion_node {key} needs one number per type '
                                 f'({len(names)} type_names)')
        fusion = {str(name): {key: float(values[key][i]) for key in FUSION_ROWS if key in values}
                  for i, name in enumerate(names)}
    return SavedModel(Path(path), params, fusion)


def output_type_names(saved: SavedModel, requested: list | None) -> list:
    """The output's type names before renaming: the saved ones, then any new ones ``requested``
    (--type-names) adds after them; ValueError if it disagrees with the saved model."""
    names = saved.type_names
    if requested is None:
        return names
    for k, (have, want) in enumerate(zip(names, requested), start=1):
        if have != want:
            raise ValueError(f'--type-names: type {k} of {saved.path.name} is {have!r}, not {want!r} '
                             f'(with --model it only adds names after the saved ones; rename with --rename)')
    if len(requested) < len(names):
        raise ValueError(f'--type-names: {len(requested)} names, {saved.path.name} has {len(names)} '
                         f'types ({", ".join(names)}); every one is kept')
    return list(requested)


def parse_renames(text: str | None) -> dict:
    """``old=new,old2=new2`` -> {old: new}; ValueError on a malformed or repeated pair."""
    renames = {}
    for item in (text or '').split(','):
        if not item.strip():
            continue
        old, sep, new = (part.strip() for part in item.partition('='))
        if not sep or not old or not new:
            raise ValueError(f'--rename: expected OLD=NEW pairs separated by commas, got {item.strip()!r}')
        if old in renames:
            raise ValueError(f'--rename: {old!r} renamed twice')
        renames[old] = new
    return renames


def renamed(names: list, renames: dict) -> list:
    """``names`` with ``renames`` applied; ValueError on an unknown type or a duplicate name."""
    unknown = [old for old in renames if old not in names]
    if unknown:
        raise ValueError(f'--rename: no road type {unknown[0]!r} (types: {", ".join(names)})')
    out = [renames.get(name, name) for name in names]
    for name in out:
        if out.count(name) > 1:
            raise ValueError(f'--rename: two road types would be named {name!r}')
    return out


def retrained_model(saved: SavedModel, names: list, data, components: int = 1,
                    seed: int = 0) -> dict:
    """Raw classifier parameters: the saved settings, the bag's types fitted, the others kept
    (see module). ``data``: ``train.read_labelled``'s (values, labels, n_clutter), or None."""
    model = dict(saved.params)
    if data is None:
        if len(names) > len(saved.type_names):
            raise ValueError(f'--type-names: new types {", ".join(names[len(saved.type_names):])} '
                             f'need a calibration bag to be fitted from')
        return model
    values, labels, n_clutter = data
    labelled = set(np.unique(labels).tolist())
    kept = {j: saved.regions(j) for j in range(1, len(saved.type_names) + 1) if j not in labelled}
    model.update(fit_road_model(values, labels, names, components, seed, kept=kept))
    model['clutter_probability'] = clutter_probability(n_clutter, len(labels) + n_clutter)
    return model


def retrained_fusion_section(saved: SavedModel, names: list, final_names: list) -> dict | None:
    """train's fusion_node section for ``final_names``, with the saved file's rows (found under
    the names before renaming, ``names``) where it has them; None as for train."""
    document = fusion_section(final_names)
    if document is None:
        return None
    section = document['fusion_node']['ros__parameters']
    for i, name in enumerate(names):
        for key, value in saved.fusion.get(name, {}).items():
            section[key][i] = value
    return document
