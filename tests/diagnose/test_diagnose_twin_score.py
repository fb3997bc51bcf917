"""The twin suite's score table (carsway.diagnose.twin.score_table) on hand-made rows."""

import numpy as np

from carsway.diagnose.twin import score_table


def row(kind, outcome, right, wrong=False, mis_set=None, err=np.nan, ratio=1.0, t=10.0, named="-", before=2.0):
    return {"kind": kind, "outcome": outcome, "right": right, "wrong_name": wrong, "mis_set_found": mis_set,
            "parameter_error": err, "misfit_ratio": ratio, "time_s": t, "mis_set": named, "misfit_before_db": before}


def test_the_table_counts_each_kind():
    rows = [row("mechanism", "mechanism", True, err=0.1, ratio=0.2), row("mechanism", "mechanism", False, wrong=True),
            row("mechanism", "nothing_missing", False, before=0.0),   # the baseline fits within noise
            row("null", "nothing_missing", True), row("null", "unexplained", True, ratio=0.8),
            row("parameter", "nothing_missing", True, mis_set=True, named="contact.conicity"),
            row("parameter", "nothing_missing", True, mis_set=False, named="creep.reduction"),
            row("parameter", "unexplained", True, mis_set="False")]  # as read back from a CSV
    tab = score_table(rows).set_index("kind")
    assert tab.loc["mechanism", "right"] == "1/3" and tab.loc["mechanism", "confident wrong name"] == 1
    # of the mechanism cases the baseline misfits beyond noise, one is named; the column is for named kinds
    assert tab.loc["mechanism", "right where visible"] == "1/2" and tab.loc["null", "right where visible"] == "-"
    assert tab.loc["mechanism", "median parameter error"] == 0.1
    assert tab.loc["null", "nothing missing"] == 1 and tab.loc["null", "unexplained"] == 1
    assert tab.loc["null", "median misfit after/before"] == 0.9
    # the parameter-only cases: how many name their mis-set parameter (a CSV's "False" is not a find)
    assert tab.loc["parameter", "mis-set named"] == "1/3" and tab.loc["null", "mis-set named"] == "-"
    # another parameter called mis-set: the parameter case's creep.reduction; none on the nulls
    assert tab.loc["parameter", "wrong mis-set"] == 1 and tab.loc["null", "wrong mis-set"] == 0
    assert tab.loc["mechanism", "wrong mis-set"] == 0 and tab.loc["mechanism", "mis-set named"] == "-"
    old = score_table([{k: v for k, v in r.items() if k != "mis_set"} for r in rows]).set_index("kind")
    assert old.loc["parameter", "wrong mis-set"] == "-"   # rows scored before the column


def test_a_mis_set_call_where_the_truth_moved_no_parameter_is_wrong():
    """On a mechanism or pair case the truth moves no file parameter beyond 0.8 stated uncertainties
    (twin._jitter), so calling one mis-set is wrong (the seventh run's mechanism-9064, yaw-damper
    unloading: "nothing is missing, but creep.reduction, creep.friction_coefficient are mis-set");
    on an outside case only the parameter it moved is right (its truth_values, as a suite CSV holds them)."""
    damper = str({"outside": "failed lateral damper", "lateral_damper.c1_nspm": 9000.0})
    rows = [row("mechanism", "nothing_missing", False, named="creep.reduction;creep.friction_coefficient")
            | {"confidence": "moderate"},
            row("mechanism", "mechanism", True),
            row("pair", "unexplained", False, named="geometry.yaw_damper_half_span_m"),
            row("outside", "nothing_missing", True, named="lateral_damper.c1_nspm") | {"truth_values": damper},
            row("outside", "unexplained", True, named="carbody.yaw_inertia_kgm2") | {"truth_values": damper},
            row("outside", "unexplained", True) | {"truth_values": damper}]
    tab = score_table(rows).set_index("kind")
    assert tab.loc["mechanism", "wrong mis-set"] == 1 and tab.loc["pair", "wrong mis-set"] == 1
    assert tab.loc["outside", "mis-set named"] == "1/3" and tab.loc["outside", "wrong mis-set"] == 1
    # of them, said with high or moderate confidence: the mechanism case's (the others have none)
    assert tab.loc["mechanism", "confident wrong mis-set"] == 1 and tab.loc["pair", "confident wrong mis-set"] == 0


def test_changed_parameters_reads_the_truth_as_run_and_as_stored():
    from carsway.diagnose.twin import changed_parameters

    assert changed_parameters("parameter", {"secondary.lateral_stiffness_npm": 3.0e5}) == {"secondary.lateral_stiffness_npm"}
    assert changed_parameters("outside", "{'outside': 'broken anti-roll bar', "
                                         "'secondary.anti_roll_stiffness_nmprad': 1.0}") == {"secondary.anti_roll_stiffness_nmprad"}
    assert changed_parameters("mechanism", {"conicity.conicity": 0.01}, "conicity") == {
        "contact.conicity", "contact.conicity_at_reference"}
    assert changed_parameters("null", {}) == set() and changed_parameters("outside", "not a dict") == set()


def test_a_mechanism_case_calling_its_own_file_parameter_mis_set_is_not_wrong():
    """The twin's creep saturation is the file's creep reduction (and friction) far off (twin._mechanism):
    the tenth run's mechanism-11067 ended "nothing is missing, but creep.reduction is mis-set" - the right
    parameter, so not a wrong mis-set; a yaw-damper unloading called a creep reduction is one."""
    rows = [row("mechanism", "nothing_missing", False, named="creep.reduction") | {"truth": "creep_saturation"},
            row("mechanism", "nothing_missing", False, named="creep.reduction") | {"truth": "yaw_damper_unloading"},
            row("pair", "unexplained", False, named="contact.conicity") | {"truth": "yaw_damper_unloading+conicity"}]
    tab = score_table(rows).set_index("kind")
    assert tab.loc["mechanism", "wrong mis-set"] == 1 and tab.loc["pair", "wrong mis-set"] == 0


def test_the_file_parameters_of_each_hidden_mechanism_are_those_it_moves():
    """MECHANISM_FILE_PARAMETERS against twin._mechanism itself: the parameters that differ from the
    vehicle it was given are among the listed ones (the conicity at the reference amplitude moves only
    with a conicity raised above it), and only flexible mode, accelerometer and track shape move none."""
    import numpy as np

    from carsway.diagnose.twin import MECHANISM_CASES, MECHANISM_FILE_PARAMETERS, _mechanism, twin_baseline

    base = twin_baseline("original")
    for key in MECHANISM_CASES:
        p = _mechanism(key, base, np.random.default_rng(3), ("carbody_front_y", "bogie_front_y"))[0]
        moved = {d for d, v in base.items() if isinstance(v, (int, float)) and p.get(d) != v}
        listed = MECHANISM_FILE_PARAMETERS.get(key, set())
        assert moved <= listed and bool(moved) == bool(listed), (key, moved)


def test_a_parameter_only_truth_stays_in_the_plausible_range():
    """twin.make_case moves one file parameter by 1.3-1.8 stated uncertainties; where that leaves the
    plausible range (creep reduction 0.665 up by 1.7 x 30 % is above 1: the fourth suite run's
    parameter-6028 stopped on it) it moves the other way, by the same factor."""
    from carsway.diagnose.twin import PARAMETER_CASES, make_case, twin_baseline
    from carsway.model.params import param_range

    base = twin_baseline("original")
    for d in PARAMETER_CASES:
        u = base.uncertainty(d)
        for seed in range(40):
            v = make_case("parameter", seed, base, which=d)["truth"].values[d]
            lo, hi = param_range(d)
            assert (lo is None or v >= lo) and (hi is None or v <= hi)
            f = v / base.get(d)
            assert 1 + 1.3 * u <= max(f, 1 / f) <= 1 + 1.8 * u
