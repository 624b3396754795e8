"""Plain per-particle, per-component loop implementation of RBMCDA for the tests.

Written independently of the vectorised core (numpy.linalg / scipy per particle, Python loops,
no shared code except parameter validation) but drawing the same random numbers in the same
order: one uniform (systematic) or N uniforms (stratified) when resampling, then N uniforms
for the associations. With the same seed both must agree to rounding.
"""
from __future__ import annotations

import copy
import math

import numpy as np
from scipy.special import gammaln, logsumexp
from scipy.stats import multivariate_normal

from road_classifier.params import validate_params


class ReferenceRBMCDA:
    def __init__(self, params, n_particles, rng, **overrides):
        p = validate_params({**params, **overrides, 'particles': n_particles})
        self.p = p
        self.n = n_particles
        self.rng = rng
        self.T = len(p['type_names'])
        self.ctype = [int(c) for c in p['component_type']]
        self.cweight = [float(w) for w in p['component_weight']]
        self.d = p['dimension']
        R = p['region_covariances']
        particle = {'m': [mu.copy() for mu in p['region_means']],
                    'P': [p['initial_mean_variance'] * np.eye(self.d) for _ in self.ctype],
                    'R': [r.copy() for r in R],
                    'alpha': [np.full(self.d, p['vb_prior_strength']) for _ in self.ctype],
                    'beta': [p['vb_prior_strength'] * np.diag(r).copy() for r in R],
                    'nu': [p['vb_prior_strength'] for _ in self.ctype],
                    'V': [p['vb_prior_strength'] * r.copy() for r in R],
                    # sensor-wide scale (+scale models): Gamma(a, b) on the precision 1/s
                    'a': p['vb_scale_prior_strength'] * self.d / 2,
                    'b': p['vb_scale_prior_strength'] * self.d / 2,
                    'last_step': [-1] * self.T, 'last_type': 0}
        self.particles = [copy.deepcopy(particle) for _ in range(n_particles)]
        self.logw = [-math.log(n_particles)] * n_particles
        self.k = 0
        if p['prior'] == 'markov':
            T, s = self.T, p['markov_stay_probability']
            self.A = [[s if i == j else (1 - s) / (T - 1) for j in range(T)] for i in range(T)] \
                if T > 1 else [[1.0]]

    def weights(self):
        z = logsumexp(self.logw)
        w = [math.exp(lw - z) for lw in self.logw]
        total = sum(w)
        return [x / total for x in w]

    def noise_estimate(self, part, c):
        kind = self.p['noise_model']
        if kind.endswith('+scale'):
            shape = part['R'][c] if kind == 'fixed+scale' else part['V'][c] / part['nu'][c]
            return part['b'] / part['a'] * shape
        if kind == 'fixed':
            return part['R'][c]
        if kind == 'vb-diag':
            return np.diag(part['beta'][c] / part['alpha'][c])
        return part['V'][c] / part['nu'][c]

    def type_prior(self, part):
        T, p = self.T, self.p
        if p['prior'] == 'uniform':
            return [1.0 / T] * T
        if p['prior'] == 'markov':
            if part['last_type'] == 0:
                return [1.0 / T] * T
            return list(self.A[part['last_type'] - 1])
        unit = 1.0 / p['nominal_rate_hz'] if p['gamma_time_unit'] == 'seconds' else 1.0
        a, b = p['gamma_shape'], p['gamma_scale']
        logs = []
        for j in range(T):
            delta = (self.k - part['last_step'][j]) * unit
            logs.append((a - 1) * math.log(delta) - delta / b - gammaln(a) - a * math.log(b))
        z = logsumexp(logs)
        eps = p['gamma_floor']
        return [(1 - eps) * math.exp(v - z) + eps / T for v in logs]

    def kalman(self, m, P, R, y):
        S = P + R
        K = P @ np.linalg.inv(S)
        m_new = m + K @ (y - m)
        P_new = P - K @ S @ K.T
        return m_new, 0.5 * (P_new + P_new.T)

    def update(self, part, c, y):
        m, P = part['m'][c], part['P'][c]
        kind, rho, its = self.p['noise_model'], self.p['vb_forgetting'], self.p['vb_iterations']
        if kind == 'fixed':
            part['m'][c], part['P'][c] = self.kalman(m, P, part['R'][c], y)
            return
        if kind.endswith('+scale'):
            a = rho * part['a'] + self.d / 2
            b_pred = rho * part['b']
            b = b_pred
            nu = rho * part['nu'][c] + 1.0
            V_pred = rho * part['V'][c]
            V = V_pred
            # E[Σ⁻¹] of the shape before the measurement
            inverse = np.linalg.inv(part['R'][c]) if kind == 'fixed+scale' \
                else part['nu'][c] * np.linalg.inv(part['V'][c])
            for _ in range(its):
                shape = part['R'][c] if kind == 'fixed+scale' else V / nu
                mn, Pn = self.kalman(m, P, b / a * shape, y)
                E = np.outer(y - mn, y - mn) + Pn
                b = b_pred + 0.5 * np.trace(inverse @ E)
                if kind == 'vb-full+scale':
                    V = V_pred + a / b * E
                    V = 0.5 * (V + V.T)
            part['a'], part['b'] = a, b
            if kind == 'vb-full+scale':
                part['nu'][c], part['V'][c] = nu, V
        elif kind == 'vb-diag':
            alpha = rho * part['alpha'][c] + 0.5
            beta_pred = rho * part['beta'][c]
            beta = beta_pred
            for _ in range(its):
                mn, Pn = self.kalman(m, P, np.diag(beta / alpha), y)
                beta = beta_pred + 0.5 * ((y - mn) ** 2 + np.diag(Pn))
            part['alpha'][c], part['beta'][c] = alpha, beta
        else:
            nu = rho * part['nu'][c] + 1.0
            V_pred = rho * part['V'][c]
            V = V_pred
            for _ in range(its):
                mn, Pn = self.kalman(m, P, V / nu, y)
                V = V_pred + np.outer(y - mn, y - mn) + Pn
                V = 0.5 * (V + V.T)
            part['nu'][c], part['V'][c] = nu, V
        part['m'][c], part['P'][c] = mn, Pn

    def step(self, y):
        n, p = self.n, self.p
        ancestors = list(range(n))
        w = self.weights()
        if self.k > 0 and 1.0 / sum(x * x for x in w) < p['resampling_threshold'] * n:
            if p['resampling'] == 'systematic':
                u0 = self.rng.random()
                positions = [(u0 + i) / n for i in range(n)]
            else:
                us = self.rng.random(n)
                positions = [(us[i] + i) / n for i in range(n)]
            ancestors = []
            for pos in positions:
                total, j = 0.0, 0
                for j in range(n):
                    total += w[j]
                    if pos < total:
                        break
                ancestors.append(j)
            self.particles = [copy.deepcopy(self.particles[a]) for a in ancestors]
            self.logw = [-math.log(n)] * n
        u = self.rng.random(n)
        C = len(self.ctype)
        associations, type_probs = [], []
        pc, V = p['clutter_probability'], p['measurement_volume']
        for i, part in enumerate(self.particles):
            for c in range(C):
                part['P'][c] = part['P'][c] + p['process_noise'] * np.eye(self.d)
            prior = self.type_prior(part)
            logs = [math.log(pc) - math.log(V) if pc > 0 else -math.inf]
            for c in range(C):
                S = part['P'][c] + self.noise_estimate(part, c)
                logs.append(multivariate_normal.logpdf(y, part['m'][c], S)
                            + math.log(prior[self.ctype[c] - 1]) + math.log(self.cweight[c])
                            + math.log1p(-pc))
            z = logsumexp(logs)
            probs = [math.exp(v - z) for v in logs]
            total, choice = 0.0, 0
            for choice in range(C + 1):
                total += probs[choice]
                if not total < u[i]:
                    break
            tp = [0.0] * (self.T + 1)
            tp[0] = probs[0]
            for c in range(C):
                tp[self.ctype[c]] += probs[c + 1]
            type_probs.append(tp)
            if choice > 0:
                self.update(part, choice - 1, y)
                t = self.ctype[choice - 1]
                part['last_step'][t - 1] = self.k
                part['last_type'] = t
                associations.append(t)
            else:
                associations.append(0)
            self.logw[i] += z
        z = logsumexp(self.logw)
        self.logw = [lw - z for lw in self.logw]
        weights = self.weights()
        probabilities = np.zeros(self.T + 1)
        for i in range(n):
            probabilities += weights[i] * np.array(type_probs[i])
        means = np.zeros((C, self.d))
        for i in range(n):
            for c in range(C):
                means[c] += weights[i] * self.particles[i]['m'][c]
        self.k += 1
        return {'ancestors': np.array(ancestors), 'associations': np.array(associations),
                'weights': np.array(weights), 'probabilities': probabilities, 'means': means}
