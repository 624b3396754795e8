"""A valid mu far below a type's lower bound (fusion parameter ``bound_conflict_sigma``).

Both are evidence on one surface's friction under the fusion's model. A surface the classifier
takes for dry (an untrained one near dry's region, test/scenarios/untrained_between.yaml) shows
the conflict: dry's episode bound 0.551 from the real dry road, then a valid mu 0.186 +- 0.027
measured on the other surface. Kept, the bound held dry's estimate and lower quantile at 0.55 on
a road of 0.19; dropped, they follow the valid mu (friction_fusion README, "A bound a valid μ contradicts").
"""
from __future__ import annotations

import numpy as np
import pytest
from fusion_drives import MS, one_type_drive


def _dry_bound_then_valid_mu(sigma, mu, variance=0.027 ** 2, bound=0.551):
    """Every particle on dry; an episode bound on dry at 1 s, a valid mu on dry at 2 s (no
    excitation span: attributed at its stamp); the last estimate at 3 s and the counters."""
    from friction_fusion.fusion import FusionParameters
    bound_at_1s = {'mu_lower_bound_valid': True, 'mu_lower_bound': bound,
                   'excitation_start_ns': 700 * MS, 'excitation_end_ns': 1000 * MS}
    valid_at_2s = {'mu': mu, 'mu_variance': variance, 'mu_valid': True}
    return one_type_drive(FusionParameters(bound_conflict_sigma=sigma), 1, 3.0,
                          {100: bound_at_1s, 200: valid_at_2s})


def test_a_valid_mu_far_below_a_bound_drops_the_bound():
    kept, kept_counters = _dry_bound_then_valid_mu(0.0, 0.186)
    dropped, counters = _dry_bound_then_valid_mu(3.0, 0.186)
    assert kept_counters['lower_bounds_fused'] == counters['lower_bounds_fused'] == 1
    assert kept_counters['floors_dropped'] == 0
    assert counters['floors_dropped'] == 1 and counters['particle_floors_dropped'] == 20
    # kept: the bound holds dry at 0.55 on a road measured at 0.19
    assert kept['type_mu'][0] == pytest.approx(0.551, abs=0.005)
    assert kept['type_mu_lower_quantile'][0] == pytest.approx(0.551, abs=1e-6)
    # dropped: the Kalman posterior of the prior (1.0 +- 0.4) and the valid mu, untruncated there
    prior_var = 0.16 + 4e-6 * 2.0
    r = 0.027 ** 2
    mean = (1.0 * r + 0.186 * prior_var) / (prior_var + r)
    std = np.sqrt(prior_var * r / (prior_var + r) + 4e-6 * 1.0)
    assert dropped['type_mu'][0] == pytest.approx(mean, abs=1e-4)
    assert dropped['type_mu_lower_quantile'][0] == pytest.approx(mean - 1.6449 * std, abs=1e-4)
    assert dropped['type_mu_lower_quantile'][0] < 0.186 < kept['type_mu_lower_quantile'][0]


def test_a_valid_mu_consistent_with_the_bound_keeps_it():
    """0.52 +- 0.027 against the bound 0.551: 1.1 sigma below it, not a conflict at 3 sigma; the
    estimate is the same as with the rule off, bit for bit."""
    on, counters = _dry_bound_then_valid_mu(3.0, 0.52)
    off, _ = _dry_bound_then_valid_mu(0.0, 0.52)
    assert counters['floors_dropped'] == 0
    assert np.array_equal(on['type_mu'], off['type_mu'])
    assert np.array_equal(on['type_mu_lower_quantile'], off['type_mu_lower_quantile'])
    assert on['type_mu_lower_quantile'][0] == pytest.approx(0.551, abs=1e-6)


def test_the_parameter_is_checked():
    from friction_fusion.fusion import FusionParameters
    assert FusionParameters().bound_conflict_sigma == 3.0
    with pytest.raises(ValueError, match='bound_conflict_sigma'):
        FusionParameters.from_dict({'bound_conflict_sigma': -1.0})
