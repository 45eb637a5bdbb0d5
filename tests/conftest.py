"""Shared fixtures: small phantom cohorts written once per session under pytest's tmp dirs."""

from __future__ import annotations

import pytest

from cmcfit.simulate import PhantomOptions, simulate_cohort


@pytest.fixture(scope="session")
def phantom_dir(tmp_path_factory):
    """One subject, both hands, two noisy repetitions of 1200 samples each, as TRC."""
    out = tmp_path_factory.mktemp("phantom")
    truth = simulate_cohort(out, n_subjects=1, options=PhantomOptions(n_samples=1200), seed=7)
    return out, truth
