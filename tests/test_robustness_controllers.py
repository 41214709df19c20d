"""Property-based robustness of the formulations and of every named controller on random states.

States are random configurations within the joint limits, targets near or far from the end
effector, and obstacles near the links (some exactly on them), built by hypothesis; plus states
along random scenarios from :func:`baselines.scenario_states.sample_states`.

Which controllers keep their output inside the joint velocity bounds ``eta- <= q_dot <= eta+``
of their problem (asserted below):

- ``qp``, ``jn``: hard constraints of the QP, also in the slack fallback.
- ``dual-net``: its output is projected onto the bounds.
- ``zero``: trivially.
- ``dann``, ``dann-eq10``, ``dann-floor``: only a penalty term of the energy, weighted like the tracking term, so
  a demanding target pushes the output past the bounds (hypothesis found 0.17 rad/s over the
  1 rad/s limit of joint 1 for a 2 m/s target velocity).
- ``eq4`` (documented as unbounded) and ``pinv`` (no bounds in the scheme): unbounded.

For every controller the violation is reported: ``residuals.bounds`` equals the violation
recomputed from the formulation's bounds. The policy adapter clips actions to the action space
whatever the controller returns.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from baselines.formulations import Formulation, FormulationOptions
from baselines.policy import CONTROLLER_NAMES, make_controller
from baselines.results import SolveStatus
from baselines.scenario_states import sample_states
from pa10_gym.robot import PA10_7C
from pa10_gym.state import KinematicState

BOUNDED = ("qp", "jn", "dual-net", "zero")
PENALISED = ("dann", "dann-eq10", "dann-floor")
UNBOUNDED = ("eq4", "pinv")
#: Largest accepted violation of the velocity bounds by a bounded controller [rad/s].
BOUND_TOLERANCE = 1e-6
N_STATES = 3
K = 4
SETTINGS = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def test_every_registered_controller_is_classified():
    groups = (BOUNDED, PENALISED, UNBOUNDED)
    assert sorted(name for group in groups for name in group) == sorted(CONTROLLER_NAMES)


@st.composite
def kinematic_states(draw: st.DrawFn) -> KinematicState:
    """A batch of ``N_STATES`` states with obstacles near (or exactly on) the links."""
    unit = st.floats(-1.0, 1.0, allow_nan=False)
    q = draw(arrays(np.float64, (N_STATES, 7), elements=unit)) * PA10_7C.position_limits
    kin = PA10_7C.forward(q)
    starts, ends = PA10_7C.link_segments(kin)
    link = draw(arrays(np.int64, (N_STATES, K), elements=st.integers(0, 3)))
    s = draw(arrays(np.float64, (N_STATES, K), elements=st.floats(0.0, 1.0)))
    rows = np.arange(N_STATES)[:, None]
    on_link = starts[rows, link] + s[..., None] * (ends - starts)[rows, link]
    offset = draw(arrays(np.float64, (N_STATES, K, 3), elements=st.sampled_from([0.0, 0.01, -0.03, 0.08])))
    target_offset = draw(arrays(np.float64, (N_STATES, 3), elements=st.floats(-2.0, 2.0)))
    return KinematicState(
        q=q,
        target_position=kin.origins[..., -1, :] + target_offset,
        target_velocity=draw(arrays(np.float64, (N_STATES, 3), elements=st.floats(-3.0, 3.0))),
        obstacle_positions=on_link + offset,
        obstacle_velocities=draw(arrays(np.float64, (N_STATES, K, 3), elements=st.floats(-0.5, 0.5))),
        obstacle_radii=draw(arrays(np.float64, (N_STATES, K), elements=st.floats(0.0, 0.06))),
        obstacle_mask=draw(arrays(np.bool_, (N_STATES, K))),
    )


@SETTINGS
@given(state=kinematic_states(), scheme=st.sampled_from(["tracking", "escape", "halfspace", "octant"]))
def test_every_formulation_gives_finite_problem_data(state, scheme):
    problem = Formulation(scheme, FormulationOptions())(state)
    for name in ("equality_matrix", "equality_target", "inequality_matrix", "inequality_bound"):
        values = getattr(problem, name)
        assert np.isfinite(values).all(), f"{scheme}: {name} has non-finite entries"
    assert not np.isnan(problem.lower).any() and not np.isnan(problem.upper).any()
    assert np.all(problem.lower <= problem.upper)


def _check_result(name: str, state: KinematicState, result) -> None:
    x = result.joint_velocity
    assert x.shape == state.q.shape
    assert np.isfinite(x).all(), f"{name} returned non-finite joint velocities"
    assert set(np.unique(result.status)) <= {int(s) for s in SolveStatus}
    for field in ("equality", "inequality", "bounds"):
        assert np.isfinite(getattr(result.residuals, field)).all(), f"{name}: residuals.{field} not finite"
    assert np.isfinite(result.slack).all() and np.isfinite(result.network_residual).all()
    lower, upper = Formulation("halfspace", FormulationOptions()).velocity_bounds(state.q)
    violation = np.max(np.maximum(np.maximum(lower - x, x - upper), 0.0), axis=-1)
    np.testing.assert_allclose(result.residuals.bounds, violation, rtol=1e-12, atol=1e-12, err_msg=name)
    if name in BOUNDED:
        assert np.all(result.residuals.bounds <= BOUND_TOLERANCE), (
            f"{name} left its velocity bounds by {result.residuals.bounds.max()} rad/s"
        )
        assert np.all(np.abs(x) <= PA10_7C.velocity_limits + BOUND_TOLERANCE)


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
@SETTINGS
@given(state=kinematic_states())
def test_controllers_are_finite_bounded_where_they_bound_and_batches_match_single_states(name, state):
    batched = make_controller(name)
    result = batched(state)
    _check_result(name, state, result)
    for i in range(N_STATES):
        single = make_controller(name)(state[i])
        _check_result(name, state[i], single)
        scale = np.maximum(np.abs(result.joint_velocity[i]), PA10_7C.velocity_limits)
        np.testing.assert_allclose(
            single.joint_velocity, result.joint_velocity[i], rtol=0, atol=1e-6 * scale.max(), err_msg=name
        )
        if name != "dual-net":  # its status can differ: see the xfail test below
            assert single.status == result.status[i], f"{name}: status of state {i} differs between batch and single"
        assert single.degenerate == result.degenerate[i]


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
def test_controllers_stay_finite_on_scenario_states_over_repeated_calls(name):
    state = sample_states(np.random.default_rng(3), 16)
    controller = make_controller(name)
    for _ in range(3):  # networks run on their kept state after the first call
        _check_result(name, state, controller(state))


@pytest.mark.parametrize("name", UNBOUNDED)
def test_unbounded_controllers_report_their_bound_violation_in_the_residuals(name):
    rng = np.random.default_rng(5)
    state = sample_states(rng, 16)
    far = dataclasses.replace(state, target_velocity=state.target_velocity + 5.0)
    result = make_controller(name)(far)
    x = result.joint_velocity
    problem = Formulation("halfspace", FormulationOptions())(far)
    violation = np.max(np.maximum(np.maximum(problem.lower - x, x - problem.upper), 0.0), axis=-1)
    assert np.isfinite(x).all()
    assert np.any(violation > 0.0), f"{name} was expected to leave the velocity bounds for a 5 m/s target"
    np.testing.assert_allclose(result.residuals.bounds, violation, rtol=1e-12, atol=1e-12)


def test_penalised_bounds_of_the_annealing_network_give_way_to_a_demanding_target():
    q = np.array([0.0, 1.6406095, 0.0, 0.0, 0.0, 0.0, 0.0])  # found by hypothesis
    state = KinematicState(
        q=q,
        target_position=PA10_7C.end_effector_position(q),
        target_velocity=np.array([0.0, 2.0, 0.0]),
        obstacle_positions=np.zeros((4, 3)),
        obstacle_velocities=np.zeros((4, 3)),
        obstacle_radii=np.zeros(4),
        obstacle_mask=np.zeros(4, bool),
    )
    for name in PENALISED:
        result = make_controller(name)(state)
        assert result.joint_velocity[0] > 1.3 * PA10_7C.velocity_limits[0], name
        assert result.residuals.bounds > 0.3 and result.status == SolveStatus.SOLVED
    exact = make_controller("qp")(state)
    assert exact.residuals.bounds <= BOUND_TOLERANCE and exact.status == SolveStatus.RELAXED


def _from_hex(values: list[str]) -> np.ndarray:
    return np.array([float.fromhex(v) for v in values])


def test_dual_network_status_of_a_state_does_not_depend_on_the_batch():
    """With ``y`` in the thousands, an absolute Newton tolerance was decided by rounding, which differs
    between a batch and a single state; the relative, per-state criterion decides alike."""
    q = _from_hex(["0x1.8b6bfac763d69p+1", "0x1.a3fefbe6956ecp+0", "0x1.84b8404a84db9p+1", "0x1.320f999bc6c47p+1",
                   "0x1.1cd675bb04a9cp+2", "0x1.709d10d3e7eabp+1", "0x1.1cd675bb04a9cp+2"])  # fmt: skip
    centre = _from_hex(["-0x1.c0cebb17a20e5p-2", "0x1.12619cc29557ep-5", "0x1.2eb4478f053ccp-2"])
    single = KinematicState(
        q=q,
        target_position=_from_hex(["-0x1.627a5244f84b0p-3", "-0x1.388fe150606ecp-5", "0x1.2c8ebd42b754ap-1"]),
        target_velocity=np.zeros(3),
        obstacle_positions=np.tile(centre, (4, 1)),
        obstacle_velocities=np.full((4, 3), -0.5),
        obstacle_radii=np.zeros(4),
        obstacle_mask=np.ones(4, bool),
    )  # found by hypothesis (seed 1); four coincident obstacles
    batch = KinematicState(**{k: np.stack([getattr(single, k)] * 3) for k in KinematicState.__dataclass_fields__})
    one, three = make_controller("dual-net")(single), make_controller("dual-net")(batch)
    np.testing.assert_allclose(three.joint_velocity[0], one.joint_velocity, rtol=0, atol=1e-9)
    assert three.status[0] == one.status == SolveStatus.SOLVED
    np.testing.assert_array_equal(three.iterations, np.full(3, one.iterations))
