"""`road_classifier train`: fit the road model from a labelled calibration bag.

Each road type's measurements (clutter excluded) give its region: K = 1 the sample mean and
covariance; K > 1 a Gaussian mixture fitted by EM (seeded k-means++ start). The rest of the
model follows from the data on stated principles:

- measurement volume V: the box of every region's mean +- 4 standard deviations, widened by
  10 % of its size per side (clutter can land anywhere the sensor reads, not only between regions);
- initial_mean_variance: the squared standard error of the region means, median over types
  and dimensions (sigma^2 / n);
- process_noise q: the random walk may move a mean by a quarter of the median region standard
  deviation in 2000 steps (100 s at 20 Hz): q = (sigma/4)^2 / 2000;
- clutter_probability p_c: the labelled clutter fraction of the bag's measurements, (c + 1) /
  (n + 2) (Laplace's rule, so a bag without clutter does not make clutter impossible), at least
  0.005 (a single outlier must always have somewhere to go);
- noise_model (``--noise-model``): fixed+scale by default, since the sensor on the road is rarely
  as clean as on its calibration drive: the trained region covariances times one sensor-wide
  factor learnt from every measurement (measured in road_classifier/README.md).

The file also gets a ``fusion_node`` section for the same road types, so one trained file
configures the whole graph (``offline --params``, or ``--params-file`` for all three nodes):
``type_names`` in the classifier's order, and each type's prior mu from friction_fusion's
config/fusion.yaml where that file knows the name; a surface it does not know gets the broad
prior mu 0.65, variance 0.16 (std 0.4: anything from ice to dry tarmac; the 5 % lower quantile
is then 0 until the type's friction is measured). ``--no-fusion-section`` leaves it out.

``--model SAVED.yaml`` starts from a kept model (one the classifier saved with its born types,
or any trained file): label k of the bag is type k of its ``type_names``; the types the bag
labels are fitted as above, the others keep the saved regions exactly; the volume box holds
every region, the kept ones included; the saved settings and the fusion section's prior mu
(the fusion's learnt mu) are kept (retrain.py). ``--rename new_1=slush`` renames types in both
sections. With ``--model`` the bag may be left out: the saved model is written again, renamed.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml
from friction_io.cli import UserError, print_json_line, run_cli

from .params import SETTINGS, to_ros_parameters, validate_params

DEFAULT_NAMES = ['dry_tarmac', 'wet_tarmac', 'snow', 'ice']
MIN_CLUTTER_PROBABILITY = 0.005
UNKNOWN_SURFACE_PRIOR = (0.65, 0.16)     # mu, variance of a surface fusion.yaml does not name


def fit_mixture(values: np.ndarray, k: int, rng: np.random.Generator, iterations: int = 200):
    """(weights (k,), means (k,d), covariances (k,d,d)) of a k-component Gaussian mixture (EM)."""
    n, d = values.shape
    if n < k * (d + 1):
        raise ValueError(f'{n} samples are too few for {k} components in {d} dimensions')
    if k == 1:
        return np.ones(1), values.mean(0)[None], np.cov(values.T, bias=False).reshape(1, d, d)
    centres = [values[rng.integers(n)]]
    for _ in range(1, k):                      # k-means++ seeding
        dist = np.min([np.sum((values - c) ** 2, axis=1) for c in centres], axis=0)
        centres.append(values[rng.choice(n, p=dist / dist.sum())])
    means = np.array(centres)
    covs = np.broadcast_to(np.cov(values.T).reshape(d, d), (k, d, d)).copy()
    weights = np.full(k, 1.0 / k)
    floor = 1e-9 * np.trace(covs[0]) * np.eye(d)
    previous = -np.inf
    for _ in range(iterations):
        diff = values[:, None, :] - means[None]                       # (n,k,d)
        chol = np.linalg.cholesky(covs)
        z = np.linalg.solve(chol[None], diff[..., None])[..., 0]
        log_det = 2 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(1)
        log_resp = np.log(weights) - 0.5 * (np.sum(z * z, -1) + log_det + d * np.log(2 * np.pi))
        top = log_resp.max(1, keepdims=True)
        log_lik = top[:, 0] + np.log(np.exp(log_resp - top).sum(1))
        resp = np.exp(log_resp - log_lik[:, None])
        total = resp.sum(0)
        weights = total / n
        means = resp.T @ values / total[:, None]
        diff = values[:, None, :] - means[None]
        covs = np.einsum('nk,nki,nkj->kij', resp, diff, diff) / total[:, None, None] + floor
        if log_lik.sum() - previous < 1e-8 * n:
            break
        previous = log_lik.sum()
    return weights, means, covs


def fit_road_model(values: np.ndarray, labels: np.ndarray, type_names: list, components: int = 1,
                   seed: int = 0, kept: dict | None = None) -> dict:
    """Road-model parameters (the MODEL_KEYS plus the derived settings) from labelled samples.

    ``kept`` ({type id: (weights (k,), means (k,d), covariances (k,d,d))}, retrain.py): types
    whose regions are taken as they are instead of fitted (a saved model's types the bag does
    not label). Their mixture's mean and standard deviation widen the volume box like a fitted
    type's; having no samples here, they inform neither initial_mean_variance nor process_noise.
    """
    kept = kept or {}
    rng = np.random.default_rng(seed)
    d = values.shape[1]
    ctype, cweight, means, covs = [], [], [], []
    box_means, box_stds, stds, counts = [], [], [], []
    for j in range(1, len(type_names) + 1):
        if j in kept:
            w, m, c = (np.asarray(a, dtype=float) for a in kept[j])
            centre = w @ m                                   # the mixture's moments
            spread = np.einsum('k,kij->ij', w, c + np.einsum('ki,kj->kij', m - centre, m - centre))
            box_means.append(centre)
            box_stds.append(np.sqrt(np.diag(spread)))
        else:
            rows = values[labels == j]
            if len(rows) == 0:
                raise ValueError(f'no labelled measurements of road type {j} ({type_names[j - 1]})')
            try:
                w, m, c = fit_mixture(rows, components, rng)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise ValueError(f'road type {type_names[j - 1]}: {exc}') from None
            std = np.sqrt(np.diag(np.cov(rows.T).reshape(d, d)))
            box_means.append(rows.mean(0))
            box_stds.append(std)
            stds.append(std)
            counts.append(len(rows))
        ctype += [j] * len(w)
        cweight += np.asarray(w, dtype=float).tolist()
        means.append(np.asarray(m, dtype=float).reshape(-1, d))
        covs.append(np.asarray(c, dtype=float).reshape(-1, d, d))
    means, covs = np.concatenate(means), np.concatenate(covs)
    stds, box_means, box_stds = np.array(stds), np.array(box_means), np.array(box_stds)
    low, high = (box_means - 4 * box_stds).min(0), (box_means + 4 * box_stds).max(0)
    size = high - low
    volume = float(np.prod(1.2 * size))
    sigma = float(np.median(stds))
    return {'type_names': list(type_names), 'dimension': d, 'component_type': ctype,
            'component_weight': cweight, 'region_means': means.ravel().tolist(),
            'region_covariances': covs.ravel().tolist(), 'measurement_volume': volume,
            'initial_mean_variance': float(np.median(stds ** 2 / np.array(counts)[:, None])),
            'process_noise': (sigma / 4) ** 2 / 2000}


def clutter_probability(n_clutter: int, n_labelled: int) -> float:
    """p_c from a labelled bag: Laplace's rule of succession, floored."""
    return max(MIN_CLUTTER_PROBABILITY, (n_clutter + 1) / (n_labelled + 2))


def read_labelled(path) -> tuple[np.ndarray, np.ndarray, int]:
    """(values (m,d), road_type labels (m,), labelled clutter count) of a bag; the values and
    labels leave the clutter measurements out."""
    from friction_io.bag import read_bag
    values, truth = {}, {}
    for item in read_bag(path, ['/road/surface', '/ground_truth/road'],
                         required=['/road/surface', '/ground_truth/road']):
        if item.topic == '/road/surface':
            values[item.stamp_ns] = np.asarray(item.msg.values, dtype=float)
        else:
            truth[item.stamp_ns] = (int(item.msg.road_type), bool(item.msg.clutter))
    labelled = [s for s in sorted(values) if s in truth and np.all(np.isfinite(values[s]))]
    rows = [(values[s], truth[s][0]) for s in labelled if not truth[s][1] and truth[s][0] > 0]
    n_clutter = len(labelled) - len(rows)
    if not rows:
        raise UserError(f'{path}: no labelled non-clutter road measurements')
    dims = {len(v) for v, _ in rows}
    if len(dims) != 1:
        raise UserError(f'{path}: road measurements of several dimensions {sorted(dims)}')
    return np.array([v for v, _ in rows]), np.array([t for _, t in rows]), n_clutter


def fusion_section(type_names: list) -> dict | None:
    """The fusion_node parameters matching ``type_names`` (priors from friction_fusion's
    config/fusion.yaml by name, else UNKNOWN_SURFACE_PRIOR); None when friction_fusion is not
    installed."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        share = Path(get_package_share_directory('friction_fusion'))
    except (ImportError, PackageNotFoundError):
        return None
    from friction_io.params import load_node_parameters
    try:
        params = load_node_parameters(share / 'config' / 'fusion.yaml', 'fusion_node')
        known = {name: (mu, var, q) for name, mu, var, q in zip(
            params['type_names'], params['prior_mu'], params['prior_mu_variance'], params['process_noise'])}
        default_q = float(np.median(params['process_noise']))
    except (ValueError, KeyError, TypeError):
        return None
    rows = [known.get(name, (*UNKNOWN_SURFACE_PRIOR, default_q)) for name in type_names]
    return {'fusion_node': {'ros__parameters': {
        'type_names': list(type_names), 'prior_mu': [float(r[0]) for r in rows],
        'prior_mu_variance': [float(r[1]) for r in rows], 'process_noise': [float(r[2]) for r in rows]}}}


def main(argv=None):
    parser = argparse.ArgumentParser(prog='road_classifier train', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('calib_bag', nargs='?',
                        help='labelled bag with /road/surface and /ground_truth/road (optional '
                             'with --model: then the saved model is only renamed and written again)')
    parser.add_argument('-o', '--output', required=True, help='parameter file to write (YAML)')
    parser.add_argument('--model', metavar='SAVED.yaml',
                        help='start from this classifier parameter file (saved on line or trained): '
                             'types the bag does not label keep its regions (see retrain.py)')
    parser.add_argument('--rename', metavar='OLD=NEW,...',
                        help='rename road types in both sections, e.g. new_1=slush')
    parser.add_argument('--components', type=int, default=1, help='Gaussian components per type')
    parser.add_argument('--type-names', default=None,
                        help=f'comma-separated names of types 1..T (default {",".join(DEFAULT_NAMES)}; '
                             'with --model the saved names, and new names may follow them)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the EM start')
    parser.add_argument('--noise-model', choices=SETTINGS['noise_model'].choices, default=None,
                        help=f'region covariance model written to the file (default '
                             f'{SETTINGS["noise_model"].default}: follows a sensor noisier than on '
                             f'this calibration drive; with --model the saved one)')
    parser.add_argument('--no-fusion-section', action='store_true',
                        help='write only the classifier_node section')
    args = parser.parse_args(argv)
    # retrain builds on this module's fitting, hence imported here
    from .retrain import (load_saved, output_type_names, parse_renames, renamed,
                          retrained_fusion_section, retrained_model)
    if args.components < 1:
        raise UserError('--components must be at least 1')
    if args.calib_bag is None and args.model is None:
        raise UserError('a calibration bag is needed (or --model SAVED.yaml to rename or '
                        're-export a saved model)')
    output = Path(args.output)
    if not output.parent.exists():
        raise UserError(f'output directory {output.parent} does not exist')
    requested = None if args.type_names is None else \
        [n.strip() for n in args.type_names.split(',') if n.strip()]
    try:
        saved = load_saved(args.model) if args.model else None
        names = (requested or DEFAULT_NAMES) if saved is None else output_type_names(saved, requested)
        final = renamed(names, parse_renames(args.rename))
    except ValueError as exc:
        raise UserError(str(exc)) from None
    data = read_labelled(args.calib_bag) if args.calib_bag else None
    if data is not None and data[1].max() > len(names):
        raise UserError(f'the bag has road type {data[1].max()} but only {len(names)} names' +
                        (f' ({args.model} has {len(saved.type_names)} types: name new ones with '
                         f'--type-names)' if saved else ''))
    try:
        if saved is None:
            values, labels, n_clutter = data
            model = fit_road_model(values, labels, names, args.components, args.seed)
            model['clutter_probability'] = clutter_probability(n_clutter, len(labels) + n_clutter)
        else:
            model = retrained_model(saved, names, data, args.components, args.seed)
        model['type_names'] = final
        model['noise_model'] = args.noise_model or model.get('noise_model',
                                                             SETTINGS['noise_model'].default)
        params = validate_params(model)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    document = to_ros_parameters(params)
    fusion = None if args.no_fusion_section else (
        fusion_section(final) if saved is None else retrained_fusion_section(saved, names, final))
    if fusion is not None:
        document.update(fusion)
    n_labelled, n_clutter = (0, 0) if data is None else (len(data[1]), data[2])
    source = 'no bag' if data is None else Path(args.calib_bag).name
    header = (f'# road_classifier parameters trained by `road_classifier train` from {source}'
              + (f', starting from {Path(args.model).name}' if saved else '') +
              f'\n# ({n_labelled} labelled measurements, {n_clutter} labelled clutter, '
              f'{args.components} component(s) per fitted type). Every filter setting is listed.\n'
              + ('# fusion_node: the same road types, priors by name (see `road_classifier train '
                 '--help`).\n' if fusion else ''))
    output.write_text(header + yaml.safe_dump(document, sort_keys=False, default_flow_style=None,
                                              width=100))
    summary = {'output': str(output), 'measurements': int(n_labelled),
               'types': len(final), 'gaussian_components': int(len(params['component_type'])),
               'measurement_volume': params['measurement_volume'],
               'clutter_probability': params['clutter_probability'],
               'noise_model': params['noise_model'], 'fusion_section': fusion is not None}
    if saved is not None:
        fitted = set() if data is None else set(np.unique(data[1]).tolist())
        summary.update(model=str(args.model), type_names=final,
                       fitted_types=[n for j, n in enumerate(final, 1) if j in fitted],
                       kept_types=[n for j, n in enumerate(final, 1) if j not in fitted])
    print_json_line(summary)


def entry_point():
    sys.exit(run_cli(main, prog='road_classifier train'))
