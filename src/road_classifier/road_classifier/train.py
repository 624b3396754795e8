"""`road_classifier train`: fit the road model from a labelled calibration bag.

Each road type's measurements (clutter excluded) give its region: K = 1 the sample mean and
covariance; K > 1 a Gaussian mixture fitted by EM (seeded k-means++ start). The rest of the
model follows from the data on stated principles:

- measurement volume V: the box of every region's mean +- 4 standard deviations, widened by
  10 % of its size per side (clutter can land anywhere the sensor reads, not only between regions);
- initial_mean_variance: the squared standard error of the region means, median over types
  and dimensions (sigma^2 / n);
- process_noise q: the random walk may move a mean by a quarter of the median region standard
  deviation in 2000 steps (100 s at 20 Hz): q = (sigma/4)^2 / 2000.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml
from friction_io.cli import UserError, print_json_line, run_cli

from .params import to_ros_parameters, validate_params

DEFAULT_NAMES = ['dry_tarmac', 'wet_tarmac', 'snow', 'ice']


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
                   seed: int = 0) -> dict:
    """Road-model parameters (the MODEL_KEYS plus the derived settings) from labelled samples."""
    rng = np.random.default_rng(seed)
    d = values.shape[1]
    ctype, cweight, means, covs, stds, counts = [], [], [], [], [], []
    for j in range(1, len(type_names) + 1):
        rows = values[labels == j]
        if len(rows) == 0:
            raise ValueError(f'no labelled measurements of road type {j} ({type_names[j - 1]})')
        try:
            w, m, c = fit_mixture(rows, components, rng)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise ValueError(f'road type {type_names[j - 1]}: {exc}') from None
        ctype += [j] * len(w)
        cweight += w.tolist()
        means.append(m)
        covs.append(c)
        std = np.sqrt(np.diag(np.cov(rows.T).reshape(d, d)))
        stds.append(std)
        counts.append(len(rows))
    means, covs = np.concatenate(means), np.concatenate(covs)
    stds = np.array(stds)
    type_means = np.array([values[labels == j].mean(0) for j in range(1, len(type_names) + 1)])
    low, high = (type_means - 4 * stds).min(0), (type_means + 4 * stds).max(0)
    size = high - low
    volume = float(np.prod(1.2 * size))
    sigma = float(np.median(stds))
    return {'type_names': list(type_names), 'dimension': d, 'component_type': ctype,
            'component_weight': cweight, 'region_means': means.ravel().tolist(),
            'region_covariances': covs.ravel().tolist(), 'measurement_volume': volume,
            'initial_mean_variance': float(np.median(stds ** 2 / np.array(counts)[:, None])),
            'process_noise': (sigma / 4) ** 2 / 2000}


def read_labelled(path) -> tuple[np.ndarray, np.ndarray]:
    """(values (m,d), road_type labels (m,)) of a bag, clutter measurements left out."""
    from friction_io.bag import read_bag
    values, truth = {}, {}
    for item in read_bag(path, ['/road/surface', '/ground_truth/road'],
                         required=['/road/surface', '/ground_truth/road']):
        if item.topic == '/road/surface':
            values[item.stamp_ns] = np.asarray(item.msg.values, dtype=float)
        else:
            truth[item.stamp_ns] = (int(item.msg.road_type), bool(item.msg.clutter))
    rows = [(values[s], truth[s][0]) for s in sorted(values)
            if s in truth and not truth[s][1] and truth[s][0] > 0 and np.all(np.isfinite(values[s]))]
    if not rows:
        raise UserError(f'{path}: no labelled non-clutter road measurements')
    dims = {len(v) for v, _ in rows}
    if len(dims) != 1:
        raise UserError(f'{path}: road measurements of several dimensions {sorted(dims)}')
    return np.array([v for v, _ in rows]), np.array([t for _, t in rows])


def main(argv=None):
    parser = argparse.ArgumentParser(prog='road_classifier train', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('calib_bag', help='labelled bag with /road/surface and /ground_truth/road')
    parser.add_argument('-o', '--output', required=True, help='parameter file to write (YAML)')
    parser.add_argument('--components', type=int, default=1, help='Gaussian components per type')
    parser.add_argument('--type-names', default=','.join(DEFAULT_NAMES),
                        help='comma-separated names of types 1..T (default %(default)s)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the EM start')
    args = parser.parse_args(argv)
    if args.components < 1:
        raise UserError('--components must be at least 1')
    output = Path(args.output)
    if not output.parent.exists():
        raise UserError(f'output directory {output.parent} does not exist')
    names = [n.strip() for n in args.type_names.split(',') if n.strip()]
    values, labels = read_labelled(args.calib_bag)
    if labels.max() > len(names):
        raise UserError(f'the bag has road type {labels.max()} but only {len(names)} names')
    try:
        model = fit_road_model(values, labels, names, args.components, args.seed)
        params = validate_params(model)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    header = (f'# road_classifier parameters trained by `road_classifier train` from '
              f'{Path(args.calib_bag).name}\n# ({len(labels)} labelled measurements, '
              f'{args.components} component(s) per type). Every filter setting is listed.\n')
    output.write_text(header + yaml.safe_dump(to_ros_parameters(params), sort_keys=False,
                                              default_flow_style=None, width=100))
    print_json_line({'output': str(output), 'measurements': int(len(labels)),
                     'types': len(names), 'gaussian_components': int(len(params['component_type'])),
                     'measurement_volume': params['measurement_volume']})


def entry_point():
    sys.exit(run_cli(main, prog='road_classifier train'))
