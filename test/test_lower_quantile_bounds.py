"""The published lower quantile next to a lower bound (fusion parameter ``lower_quantile``).

A lower bound proves mu >= b and nothing about how far above b mu lies: a traction-control or
ABS episode can reach 0.9-0.97 of the true mu. Truncating the prior at b spreads the prior's mass
below b over [b, inf) in proportion to the prior, which lifts the 5 % quantile above b by what
the prior's shape says; with a truth in the prior's lower tail (worn tyres: wet 0.38 for the
prior 0.7 +- 0.28) and b = 0.91 of it, that quantile (0.407) lay above the truth for the rest of
the visit. Censoring holds that mass on b, so the quantile never rises above what a bound proves
from the prior alone, while a valid mu's information is kept (friction_fusion README, "The lower quantile next
to a lower bound").
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from conftest import ROOT, run_exe
from fusion_drives import MS, one_type_drive



def _wet_with_one_bound(form, bound):
    """Every particle on wet from the start; one episode bound on wet at 1 s; the estimate at 2 s."""
    from friction_fusion.fusion import FusionParameters
    bound_at_1s = {'mu_lower_bound_valid': True, 'mu_lower_bound': bound,
                   'excitation_start_ns': 700 * MS, 'excitation_end_ns': 1000 * MS}
    # a bound that cannot be wrong: the two quantile forms of a hard floor (soft bounds: test_evidence.py)
    return one_type_drive(FusionParameters(lower_quantile=form, bound_outlier_probability=0.0), 2, 2.0,
                          {100: bound_at_1s})


def test_a_bound_near_a_truth_in_the_priors_tail_does_not_lift_the_quantile_above_it():
    """Wet's prior 0.7 +- 0.28 (config/fusion.yaml), truth 0.38 (its 13th percentile), one bound at
    0.346 (0.91 of the truth, as the worn-tyre drive's traction-control episode gave): the
    truncated quantile is 0.407 (above the truth), the censored one is the bound itself."""
    truncated, counters = _wet_with_one_bound('truncated', 0.346)
    assert counters['lower_bounds_fused'] == 1
    censored, _ = _wet_with_one_bound('censored', 0.346)
    assert truncated['type_mu_lower_quantile'][1] == pytest.approx(0.407, abs=0.001)   # the old figure
    assert censored['type_mu_lower_quantile'][1] == pytest.approx(0.346, abs=1e-9)      # = the bound
    assert censored['mu_lower_quantile'] <= 0.38 < truncated['mu_lower_quantile']
    # the moments are the truncated posterior's either way
    assert censored['mu'] == truncated['mu'] and censored['mu_variance'] == truncated['mu_variance']
    from friction_fusion.fusion import FusionParameters
    assert FusionParameters().lower_quantile == 'censored'                               # the default


def test_a_bound_below_the_priors_quantile_leaves_the_priors_quantile():
    """A weak bound (0.1, below wet's prior 5 % quantile): the censored quantile is the prior's own,
    0.7 - 1.645 * 0.28 = 0.239 (the bound proves less than the prior already holds); truncation at
    0.1, 2.1 sigma below the mean, lifts it to 0.277."""
    censored, _ = _wet_with_one_bound('censored', 0.1)
    truncated, _ = _wet_with_one_bound('truncated', 0.1)
    # (the prior widened by 2 s of process noise, 4e-6/s)
    assert censored['type_mu_lower_quantile'][1] == pytest.approx(0.7 + np.sqrt(0.0784 + 8e-6) * norm.ppf(0.05), abs=1e-6)
    assert truncated['type_mu_lower_quantile'][1] == pytest.approx(0.277, abs=0.001)


def test_censored_mixture_quantile_equals_a_numerical_inverse_of_its_cdf():
    """Seeded random mixtures (1-4 components, floors below, near and far above their means): the
    quantile equals the smallest x with sum_i w_i Phi((x - m_i) / s_i) [x >= f_i] >= 0.05 on a fine
    grid, and never exceeds the truncated mixture's quantile."""
    from friction_fusion.fusion.mixture import censored_mixture_quantile, truncated_mixture_quantile
    rng = np.random.default_rng(5)
    grid = np.linspace(0.0, 3.0, 60_001)
    for _ in range(40):
        k = int(rng.integers(1, 5))
        m = rng.uniform(0.05, 1.3, k)
        s = rng.uniform(0.005, 0.3, k)
        f = np.where(rng.random(k) < 0.7, np.clip(m + rng.normal(0.0, 1.5, k) * s, 0.0, None), 0.0)
        w = rng.dirichlet(np.ones(k))
        args = (w, m[:, None], (s * s)[:, None], f[:, None])
        q = censored_mixture_quantile(0.05, *args)[0]
        cdf = (w * norm.cdf((grid[:, None] - m) / s) * (grid[:, None] >= f)).sum(axis=1)
        reference = grid[np.argmax(cdf >= 0.05)]
        assert q == pytest.approx(reference, abs=6e-5)
        assert q <= truncated_mixture_quantile(0.05, *args)[0] + 1e-9


def test_worn_tyre_drive_lower_quantile_stays_below_the_truth(tmp_path):
    """The whole chain on test/scenarios/worn_lowmu_braking.yaml, seed 0 (100 s; every mu low for
    its type, 0.72/0.38/0.15/0.05, bundled parameters): measured 23.9 % of road measurements with
    the lower quantile above the truth when truncated (wet 0.407 for 0.38 after a bound at 0.346,
    ice 0.053 for 0.05 after one at 0.043), 0.05 % censored (one clutter measurement on snow read as dry)."""
    from friction_fusion.evaluation.metrics import evaluate
    from friction_fusion.sim import load_scenario, simulate_drive, write_bag
    drive = simulate_drive(load_scenario(ROOT / 'test' / 'scenarios' / 'worn_lowmu_braking.yaml'), seed=0)
    write_bag(drive, tmp_path / 'in', storage='mcap')
    run_exe('friction_fusion', 'offline', tmp_path / 'in', '-o', tmp_path / 'out', '--seed', 0,
            '--particles', 100, timeout=120, check=True)
    friction = evaluate(tmp_path / 'in', tmp_path / 'out')['friction']
    assert friction['coverage'] == 1.0
    assert friction['quantile_above_truth_fraction'] <= 0.01, friction
    assert friction['quantile_above_truth_longest_run'] <= 5, friction
