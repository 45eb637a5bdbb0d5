"""Shared fixtures: small phantom cohorts written once per session under pytest's tmp dirs."""

from __future__ import annotations

import tempfile

import pytest
from hypothesis import settings
from hypothesis.configuration import set_hypothesis_home_dir

from cmcfit.simulate import PhantomOptions, simulate_cohort

# Property tests are derandomised (the same examples on every run, so CI is reproducible) and keep
# Hypothesis's files out of the working directory.
set_hypothesis_home_dir(tempfile.mkdtemp(prefix="cmcfit-hypothesis-"))
settings.register_profile("cmcfit", derandomize=True, database=None, deadline=None)
settings.load_profile("cmcfit")


@pytest.fixture(scope="session")
def phantom_dir(tmp_path_factory):
    """One subject, both hands, two noisy repetitions of 1200 samples each, as TRC."""
    out = tmp_path_factory.mktemp("phantom")
    truth = simulate_cohort(out, n_subjects=1, options=PhantomOptions(n_samples=1200), seed=7)
    return out, truth


def pytest_terminal_summary(terminalreporter):
    """Print what tests recorded as ``fuzz_summary`` (the fuzz case count and time)."""
    lines = []
    for reports in terminalreporter.stats.values():
        for report in reports:
            for name, value in getattr(report, "user_properties", ()):
                if name == "fuzz_summary" and value not in lines:
                    lines.append(value)
    if lines:
        terminalreporter.write_sep("-", "fuzzing")
        for line in lines:
            terminalreporter.write_line(line)
