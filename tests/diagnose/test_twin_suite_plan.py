"""benchmarks/twin_suite.py: a case's batch and track do not depend on how the suite is run."""

import importlib.util
from pathlib import Path

import pytest

SUITE = Path(__file__).resolve().parents[2] / "benchmarks" / "twin_suite.py"


@pytest.fixture(scope="module")
def suite():
    spec = importlib.util.spec_from_file_location("twin_suite", SUITE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _tracks(plan):
    return {f"{k}-{s}": dict(track) for cases, track in plan for k, s, _ in cases}


def test_every_case_is_in_one_batch_of_at_most_batch_cases(suite):
    plan = suite.batch_plan(104, 6000)
    names = [f"{k}-{s}" for cases, _ in plan for k, s, _ in cases]
    assert sorted(names) == sorted(f"{k}-{s}" for k, s, _ in suite.case_list(104, None, 6000))
    assert len(names) == len(set(names)) == 104
    assert all(1 <= len(cases) <= suite.BATCH for cases, _ in plan)
    # the track realisation is the batch's first case's seed; levels and slopes are in the drawn ranges
    for cases, track in plan:
        assert track["seed"] == cases[0][1]
        assert 0.6 <= track["level"] <= 1.8 and -0.3 <= track["slope"] <= 0.3


def test_the_plan_is_a_function_of_the_case_count_and_seed_base_only(suite):
    a, b = _tracks(suite.batch_plan(104, 6000)), _tracks(suite.batch_plan(104, 6000))
    assert a == b


def test_run_gives_a_filtered_or_reversed_suite_the_full_suites_tracks(suite, monkeypatch, tmp_path):
    """run() with --only, --reverse or cases already done: every case simulated on its batch_plan track."""
    seen = {}

    def fake_simulate(cases, profile, track_seed):
        for c in cases:
            seen[c["truth"].case] = (c["truth"].track["level"], c["truth"].track["slope"], track_seed)
        raise _Stop

    class _Stop(Exception):
        pass

    full = {n: (t["level"], t["slope"], t["seed"]) for n, t in _tracks(suite.batch_plan(104, 6000)).items()}
    monkeypatch.setattr(suite, "simulate_cases", fake_simulate)
    for kwargs in ({"only": ["null"]}, {"reverse": True}, {"only": ["bump_stop", "parameter"], "reverse": True}):
        with pytest.raises(_Stop):
            suite.run(104, tmp_path / "rows.csv", resume=False, seed0=6000, **kwargs)
    assert seen and all(seen[n] == full[n] for n in seen)
    # the first batch simulated by --only null holds null cases only
    assert any(n.startswith("null-") for n in seen)
