"""ddp_pin.scenarios: the paper's loads, defined once, and the regulated runs under them."""

import pytest

from ddp_pin import make_problem, solve
from ddp_pin.scenarios import (
    LOADS,
    NOMINAL_LOAD,
    PAPER_TESTS,
    closed_loop_runs,
    is_paper_arm,
    load_joint,
    loaded_robots,
    perturbed_robots,
)


@pytest.mark.parametrize("name", ["cartesian", "ma23"])
def test_the_bundled_arms_carry_the_nominal_load(name, request):
    """The URDFs' last body (with its load) is what the regulator assumes: 4 kg."""
    robot = request.getfixturevalue(name)
    assert is_paper_arm(robot)
    jid = robot.model.getJointId(load_joint(robot))
    assert robot.model.inertias[jid].mass == NOMINAL_LOAD
    assert PAPER_TESTS == (NOMINAL_LOAD, *LOADS) == (4.0, 2.0, 6.0)


def test_loaded_and_perturbed_robots_change_the_last_body(cartesian):
    loaded = loaded_robots(cartesian)
    assert list(loaded) == list(PAPER_TESTS)
    perturbed = perturbed_robots(cartesian)
    assert list(perturbed) == ["load 2 kg", "load 6 kg"]
    jid = cartesian.model.getJointId("z")
    for m, r in zip(LOADS, perturbed.values()):
        assert r.model.inertias[jid].mass == m
        assert loaded[m].model.inertias[jid].mass == m


def test_elsewhere_a_payload_is_added(ur5):
    assert not is_paper_arm(ur5)
    assert list(perturbed_robots(ur5, [0.5])) == ["payload +0.5 kg"]


def test_closed_loop_runs_one_per_load(cartesian):
    res = solve(make_problem(cartesian, [0.1] * 3, [0.5] * 3, 0.4))
    runs = closed_loop_runs(res, settle_time=0.1)
    assert list(runs) == ["load 2 kg", "load 6 kg"]
    # the heavier real arm sags more under the same regulator (z is vertical)
    assert runs["load 6 kg"].static_error[2] < 0 < runs["load 2 kg"].static_error[2]


def test_closed_loop_runs_pass_the_regulators_warnings_on(ur5):
    """`ddp-pin play` runs these: the regulator's warnings reach the caller (the CLI
    prints them) where they were silenced (an audit played an arm that ends 2.65 rad off
    with exit 0 and not a word). UR5, diagonal gains that lose their own nominal robot."""
    import numpy as np

    q0 = np.full(6, 0.1)
    q0[1] = -1.0
    res = solve(make_problem(ur5, q0, q0 + 0.3, 1.0, integrator="semi-implicit"))
    with pytest.warns(RuntimeWarning, match="does not bring the nominal robot itself"):
        closed_loop_runs(res, [0.5], settle_time=0.1)


@pytest.mark.parametrize(
    "loads, match",
    [("26", "give a sequence of masses"), ([4, 4], "4 kg is given twice"), ([True], "True is not"),
     ([float("nan")], "not a finite mass"), ([], "at least one mass")],
)  # fmt: skip
def test_bad_loads_are_refused(cartesian, loads, match):
    """An audit: "26" gave loads 2 and 6 (a string iterated), [4, 4] one run."""
    from ddp_pin.errors import ProblemError

    with pytest.raises(ProblemError, match=match):
        perturbed_robots(cartesian, loads)
