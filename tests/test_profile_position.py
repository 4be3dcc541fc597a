"""The generic profile's profile-position trajectory (``axis_fw.profile_position.Trapezoid``),
against hand-computed trapezoids and, when a set-point changes at once, against the kinematics a
real drive keeps: position and velocity continuous, acceleration within the profile's, the end at
rest on the target."""

from __future__ import annotations

import math

import pytest

from axis_fw.profile_position import ProfilePosition, Trapezoid


def test_trapezoid_and_triangle_durations_by_hand() -> None:
    """10000 counts at 5000 counts/s, 10000 counts/s^2: 0.5 s up, 1.5 s cruise, 0.5 s down (2.5 s);
    1000 counts never reach 5000 counts/s: peak sqrt(1000 * 10000), 2 x 0.316 s."""
    tr = Trapezoid(0, 10000, 5000, 10000, 10000)
    assert tr.duration_s == pytest.approx(2.5)
    assert tr.position(0.5) == pytest.approx(1250) and tr.position(2.0) == pytest.approx(8750)
    tri = Trapezoid(0, -1000, 5000, 10000, 10000)
    assert tri.duration_s == pytest.approx(2 * math.sqrt(0.1))
    assert tri.position(tri.duration_s / 2) == pytest.approx(-500)


@pytest.mark.parametrize("start, end, v0", [
    (0, 20000, 3000),     # moving towards the target
    (0, 20000, 9000),     # faster than the profile velocity: slows first
    (0, 20000, -4000),    # moving away: brakes, then comes back
    (0, 500, 6000),       # too fast to stop before the target: overshoots and returns
    (0, -3000, 2500),     # the target behind
])
def test_change_set_immediately_keeps_the_motion_continuous(start: float, end: float, v0: float) -> None:
    """From any velocity: starts at (start, v0), ends at rest on the target, and in between the
    position and velocity are continuous with |acceleration| <= the profile's."""
    v, a, d = 5000.0, 10000.0, 8000.0
    tr = Trapezoid(start, end, v, a, d, v0)
    assert tr.state(0.0) == pytest.approx((start, v0))
    dt = 1e-3
    n = int(tr.duration_s / dt) + 2
    states = [tr.state(k * dt) for k in range(n)]
    for (p0, v_0), (p1, v_1) in zip(states, states[1:]):
        assert abs(v_1 - v_0) <= max(a, d) * dt * (1 + 1e-6)
        assert abs(p1 - p0 - 0.5 * (v_0 + v_1) * dt) < 1.0
    assert states[-1] == pytest.approx((end, 0.0))
    assert max(abs(s[1]) for s in states) <= max(v, abs(v0)) + 1e-6


def test_a_set_point_changed_at_once_does_not_stop_the_axis() -> None:
    """Half-way through a move a new set-point with bit 5 starts from the reference's velocity (the
    reference does not drop to rest) and ends on the new target."""
    pp = ProfilePosition(0.0)
    hz = 24000
    assert pp.new_setpoint(20000, 5000, 10000, 10000, True, 0)
    pp.update(hz, hz)  # 1 s in: cruising at 5000 counts/s
    assert pp.velocity == pytest.approx(5000)
    assert pp.new_setpoint(30000, 5000, 10000, 10000, True, hz)
    pp.update(hz + 24, hz)  # 1 ms later
    assert pp.velocity == pytest.approx(5000, rel=0.01)
    t = hz
    while not pp.target_reached and t < 20 * hz:
        t += 240
        pp.update(t, hz)
    assert pp.reference == pytest.approx(30000) and pp.velocity == 0
