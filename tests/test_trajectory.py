"""Tests of dmfftc.trajectory: analytic derivatives, anchoring, geometry, config and CSV."""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest

from dmfftc.errors import ConfigError, UnknownNameError
from dmfftc.trajectory import (
    TRAJECTORIES,
    Circle,
    Lissajous,
    Paper67,
    Paper68,
    Polyline,
    Trajectory,
    trajectory_from_config,
)

ORIGIN = (0.42, -0.13, 0.61)
WAYPOINTS = ((0.03, 0.0, 0.0), (0.03, 0.04, 0.01), (-0.01, 0.02, -0.02))

CASES: dict[str, Trajectory] = {
    "paper67": Paper67(origin=ORIGIN),
    "paper68-start": Paper68(origin=ORIGIN),
    "paper68-paper": Paper68(r=0.02, T_d=25.0, anchor="paper", origin=ORIGIN),
    "circle-smooth": Circle(radius=0.05, period=8.0, normal=(1.0, 2.0, 3.0), origin=ORIGIN),
    "circle-uniform": Circle(radius=0.02, period=6.0, turns=2.0, smooth=False, origin=ORIGIN),
    "lissajous": Lissajous(origin=ORIGIN),
    "polyline": Polyline(waypoints=WAYPOINTS, speed=0.02, origin=ORIGIN),
    "polyline-abs": Polyline(waypoints=((0.5, 0.0, 0.6), (0.5, 0.1, 0.6)), relative=False),
}


def test_every_kind_has_a_case() -> None:
    assert {tr.kind for tr in CASES.values()} == set(TRAJECTORIES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_derivatives_match_finite_differences(name: str) -> None:
    tr = CASES[name]
    T = tr.nominal_duration
    rng = np.random.default_rng(1234)
    times = rng.uniform(0.0, T, size=20)
    dense = np.linspace(0.0, T, 401)
    v_scale = max(float(np.max(np.abs(tr.sample(dense)[1]))), 1e-3)
    a_scale = max(float(max(np.max(np.abs(tr.acceleration(t))) for t in dense)), 1e-4)
    h = 1e-6
    for t in times:
        fd_v = (tr.position(t + h) - tr.position(t - h)) / (2 * h)
        fd_a = (tr.velocity(t + h) - tr.velocity(t - h)) / (2 * h)
        np.testing.assert_allclose(tr.velocity(t), fd_v, rtol=0, atol=1e-7 * v_scale)
        np.testing.assert_allclose(tr.acceleration(t), fd_a, rtol=0, atol=1e-7 * a_scale)


@pytest.mark.parametrize("name", sorted(CASES))
def test_evaluate_and_sample_agree_with_position_velocity(name: str) -> None:
    tr = CASES[name]
    times = np.linspace(-0.5, 1.1 * tr.nominal_duration, 37)
    P, V = tr.sample(times)
    assert P.shape == (37, 3)
    assert V.shape == (37, 3)
    for i, t in enumerate(times):
        p, v = tr.evaluate(float(t))
        assert p.shape == (3,)
        assert v.shape == (3,)
        np.testing.assert_allclose(p, tr.position(t), rtol=0, atol=1e-15)
        np.testing.assert_allclose(v, tr.velocity(t), rtol=0, atol=1e-15)
        np.testing.assert_allclose(P[i], p, rtol=0, atol=1e-15)
        np.testing.assert_allclose(V[i], v, rtol=0, atol=1e-15)


@pytest.mark.parametrize("tr", [Paper67(origin=ORIGIN), Paper68(origin=ORIGIN)])
def test_paper_curves_start_at_origin(tr: Trajectory) -> None:
    np.testing.assert_allclose(tr.position(0.0), ORIGIN, rtol=0, atol=1e-15)


def test_paper68_as_printed_starts_offset() -> None:
    r = 0.025
    tr = Paper68(r=r, anchor="paper", origin=ORIGIN)
    expected = np.array(ORIGIN) + np.array([-4 * r, -3 * r, 0.0])
    np.testing.assert_allclose(tr.position(0.0), expected, rtol=0, atol=1e-15)
    shifted = Paper68(r=r, origin=ORIGIN)
    for t in (0.0, 3.7, 12.0):
        diff = shifted.position(t) - tr.position(t)
        np.testing.assert_allclose(diff, [4 * r, 3 * r, 0.0], rtol=0, atol=1e-15)


def test_paper67_matches_printed_formula() -> None:
    r, T_d, t = 0.03, 20.0, 7.3
    x0, y0, z0 = ORIGIN
    s = math.sin(0.5 * math.pi * t / T_d) ** 2
    expected = (
        3 * r * math.cos(2 * math.pi * s) + r * math.cos(6 * math.pi * s) - 4 * r + x0,
        3 * r * math.sin(2 * math.pi * s) + r * math.sin(6 * math.pi * s) + y0,
        -2 * r * math.sin(2 * math.pi * s) - r * math.sin(4 * math.pi * s) + z0,
    )
    got = Paper67(r=r, T_d=T_d, origin=ORIGIN).position(t)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)


def test_paper68_matches_printed_formula() -> None:
    r, T_d, t = 0.03, 30.0, 11.9
    x0, y0, z0 = ORIGIN
    s = math.sin(0.5 * math.pi * t / T_d) ** 2
    expected = (
        2 * r * math.sin(6 * math.pi * s) - r * math.sin(4 * math.pi * s) - 4 * r + x0,
        -2 * r * math.cos(6 * math.pi * s) - r * math.cos(4 * math.pi * s) + y0,
        2 / 3 * r * math.cos(6 * math.pi * s) + r / 3 * math.cos(4 * math.pi * s) - r + z0,
    )
    got = Paper68(r=r, T_d=T_d, anchor="paper", origin=ORIGIN).position(t)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)


@pytest.mark.parametrize("name", ["paper67", "paper68-start", "paper68-paper", "circle-smooth"])
def test_speed_zero_at_start_and_end(name: str) -> None:
    tr = CASES[name]
    np.testing.assert_allclose(tr.velocity(0.0), 0.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr.velocity(tr.nominal_duration), 0.0, rtol=0, atol=1e-15)
    assert np.linalg.norm(tr.velocity(0.3 * tr.nominal_duration)) > 1e-4


@pytest.mark.parametrize("name", ["paper67", "paper68-start", "paper68-paper", "circle-smooth"])
def test_closed_loops_return_to_start(name: str) -> None:
    tr = CASES[name]
    np.testing.assert_allclose(
        tr.position(tr.nominal_duration), tr.position(0.0), rtol=0, atol=1e-14
    )


@pytest.mark.parametrize("name", ["circle-smooth", "circle-uniform"])
def test_circle_geometry(name: str) -> None:
    tr = CASES[name]
    assert isinstance(tr, Circle)
    n = np.array(tr.normal) / np.linalg.norm(tr.normal)
    centre = tr.centre
    np.testing.assert_allclose(tr.position(0.0), ORIGIN, rtol=0, atol=1e-15)
    assert abs(np.linalg.norm(np.array(ORIGIN) - centre) - tr.radius) < 1e-15
    P, _ = tr.sample(np.linspace(0.0, tr.nominal_duration, 101))
    dist = np.linalg.norm(P - centre, axis=1)
    np.testing.assert_allclose(dist, tr.radius, rtol=0, atol=1e-14)
    np.testing.assert_allclose((P - centre) @ n, 0.0, rtol=0, atol=1e-14)
    # the path actually goes round: it reaches the antipode of the origin
    antipode = 2 * centre - np.array(ORIGIN)
    assert np.min(np.linalg.norm(P - antipode, axis=1)) < 0.02 * tr.radius


def test_circle_uniform_constant_speed() -> None:
    tr = CASES["circle-uniform"]
    assert isinstance(tr, Circle)
    _, V = tr.sample(np.linspace(0.0, tr.period, 50))
    expected = 2 * math.pi * tr.turns * tr.radius / tr.period
    np.testing.assert_allclose(np.linalg.norm(V, axis=1), expected, rtol=1e-12, atol=0)


def test_circle_default_plane_is_xy() -> None:
    tr = Circle(radius=0.1, period=4.0)
    np.testing.assert_allclose(tr.centre, [-0.1, 0.0, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr.position(2.0), [-0.2, 0.0, 0.0], rtol=0, atol=1e-15)


def test_lissajous_starts_at_origin_and_follows_formula() -> None:
    tr = Lissajous(origin=ORIGIN)
    np.testing.assert_allclose(tr.position(0.0), ORIGIN, rtol=0, atol=1e-15)
    t = 3.3
    A, f, ph = np.array(tr.amplitude), np.array(tr.frequency), np.array(tr.phase)
    expected = np.array(ORIGIN) + A * (np.sin(2 * np.pi * f * t + ph) - np.sin(ph))
    np.testing.assert_allclose(tr.position(t), expected, rtol=0, atol=1e-15)


def _polyline_knots(
    origin: tuple[float, ...], wps: tuple[tuple[float, ...], ...], speed: float
) -> tuple[list[np.ndarray], list[float]]:
    """Waypoints (origin first) and knot times computed independently of the module."""
    pts = [np.array(origin)] + [np.array(origin) + np.array(w) for w in wps]
    times: list[float] = []
    t = 0.0
    for a, b in itertools.pairwise(pts):
        t += max(float(np.linalg.norm(b - a)) / speed, 1e-3)
        times.append(t)
    return pts, times


def test_polyline_visits_waypoints_at_rest() -> None:
    tr = CASES["polyline"]
    assert isinstance(tr, Polyline)
    pts, times = _polyline_knots(ORIGIN, WAYPOINTS, 0.02)
    np.testing.assert_allclose(tr.knot_times, times, rtol=1e-12, atol=0)
    np.testing.assert_allclose(tr.position(0.0), ORIGIN, rtol=0, atol=1e-15)
    for p, t in zip(pts[1:], times, strict=True):
        np.testing.assert_allclose(tr.position(t), p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tr.velocity(t), 0.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tr.acceleration(t), 0.0, rtol=0, atol=1e-10)
    # holds the last point afterwards, and moves in between
    np.testing.assert_allclose(tr.position(times[-1] + 5.0), pts[-1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr.velocity(times[-1] + 5.0), 0.0, rtol=0, atol=1e-15)
    mid = 0.5 * times[0]
    np.testing.assert_allclose(tr.position(mid), 0.5 * (pts[0] + pts[1]), rtol=0, atol=1e-12)
    assert np.linalg.norm(tr.velocity(mid)) == pytest.approx(1.875 * 0.02, rel=1e-12)


def test_polyline_absolute_and_single_point() -> None:
    tr = Polyline(waypoints=((0.1, 0.2, 0.3),), relative=False, speed=0.1, origin=(0.1, 0.2, 0.0))
    assert tr.knot_times == pytest.approx((3.0,), rel=1e-12)
    np.testing.assert_allclose(tr.position(3.0), [0.1, 0.2, 0.3], rtol=0, atol=1e-15)
    moved = tr.anchored((0.0, 0.0, 0.0))
    assert moved.knot_times[0] == pytest.approx(math.sqrt(0.14) / 0.1, rel=1e-12)


def test_polyline_csv_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "wps.csv"
    path.write_text("x,y,z\n" + "".join(f"{x!r},{y!r},{z!r}\n" for x, y, z in WAYPOINTS))
    tr = Polyline.from_csv(path, speed=0.02, origin=ORIGIN)
    assert tr == CASES["polyline"]
    bare = tmp_path / "bare.csv"
    bare.write_text("\n".join(f"{x!r}, {y!r}, {z!r}" for x, y, z in WAYPOINTS) + "\n")
    assert Polyline.from_csv(bare).waypoints == WAYPOINTS
    cfg = trajectory_from_config({"kind": "polyline", "csv": "wps.csv"}, base_dir=tmp_path)
    assert isinstance(cfg, Polyline)
    assert cfg.waypoints == WAYPOINTS


@pytest.mark.parametrize(
    "text, line",
    [("x,y,z\n0.1,0.2,0.3\n0.1,oops,0.3\n", 3), ("0.1,0.2\n", 1), ("1,2,nan\n", 1)],
)
def test_polyline_bad_csv(tmp_path: Path, text: str, line: int) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ConfigError, match=rf"bad\.csv' line {line}"):
        Polyline.from_csv(path)


def test_polyline_missing_or_empty_csv(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nope\.csv"):
        Polyline.from_csv(tmp_path / "nope.csv")
    empty = tmp_path / "empty.csv"
    empty.write_text("x,y,z\n")
    with pytest.raises(ConfigError, match="no waypoint rows"):
        Polyline.from_csv(empty)


def test_anchored_moves_origin_only() -> None:
    tr = Circle(radius=0.04, period=5.0, normal=(0.0, 1.0, 0.0))
    moved = tr.anchored(np.array(ORIGIN))
    assert isinstance(moved, Circle)
    assert moved.origin == ORIGIN
    assert all(isinstance(v, float) for v in moved.origin)
    assert (moved.radius, moved.period, moved.normal) == (tr.radius, tr.period, tr.normal)
    for t in (0.0, 1.2, 4.4):
        np.testing.assert_allclose(moved.position(t) - tr.position(t), ORIGIN, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: Paper67(r=-1.0), "trajectory.r"),
        (lambda: Paper68(T_d=0.0), "trajectory.T_d"),
        (lambda: Paper68(anchor="middle"), "trajectory.anchor"),
        (lambda: Circle(radius=float("nan")), "trajectory.radius"),
        (lambda: Circle(normal=(0.0, 0.0, 0.0)), "trajectory.normal"),
        (lambda: Circle(normal=(0.0, 1.0)), "trajectory.normal"),
        (lambda: Circle(smooth="yes"), "trajectory.smooth"),
        (lambda: Lissajous(amplitude=(0.1, 0.2, 0.3, 0.4)), "trajectory.amplitude"),
        (lambda: Lissajous(frequency=(0.1, -0.2, 0.0)), "trajectory.frequency[1]"),
        (lambda: Lissajous(phase=(0.0, float("inf"), 0.0)), "trajectory.phase[1]"),
        (lambda: Paper67(origin=(0.0, 0.0)), "trajectory.origin"),
        (lambda: Paper67(origin=(0.0, float("nan"), 0.0)), "trajectory.origin[1]"),
        (lambda: Polyline(waypoints=()), "trajectory.waypoints"),
        (lambda: Polyline(waypoints=((0.0, 1.0),)), "trajectory.waypoints[0]"),
        (lambda: Polyline(speed=0.0), "trajectory.speed"),
    ],
)
def test_validation_names_the_field(make: Callable[[], object], field: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(field) + " must"):
        make()


def test_config_builds_each_kind_and_tuplifies_lists() -> None:
    tr = trajectory_from_config({"kind": "circle", "radius": 0.05, "normal": [0, 1, 0]})
    assert tr == Circle(radius=0.05, normal=(0.0, 1.0, 0.0))
    assert isinstance(tr, Circle)
    assert isinstance(tr.normal, tuple)
    poly = trajectory_from_config({"kind": "polyline", "waypoints": [[0.1, 0, 0], [0, 0.1, 0]]})
    assert isinstance(poly, Polyline)
    assert poly.waypoints == ((0.1, 0.0, 0.0), (0.0, 0.1, 0.0))
    for kind, cls in TRAJECTORIES.items():
        assert type(trajectory_from_config({"kind": kind})) is cls


def test_config_unknown_kind_lists_valid_kinds() -> None:
    with pytest.raises(UnknownNameError, match="spiral") as info:
        trajectory_from_config({"kind": "spiral"})
    for kind in TRAJECTORIES:
        assert kind in str(info.value)
    with pytest.raises(ConfigError, match=r"trajectory\.kind is required"):
        trajectory_from_config({"radius": 0.1})


@pytest.mark.parametrize(
    "params, key",
    [
        ({"kind": "circle", "foo": 1}, "'foo' for kind 'circle'"),
        ({"kind": "paper67", "origin": [0, 0, 0]}, "'origin' for kind 'paper67'"),
        ({"kind": "circle", "csv": "a.csv"}, "'csv' for kind 'circle'"),
        ({"kind": "polyline", "_points": []}, "'_points' for kind 'polyline'"),
    ],
)
def test_config_unknown_key(params: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=key):
        trajectory_from_config(params)


def test_config_csv_and_waypoints_conflict(tmp_path: Path) -> None:
    (tmp_path / "w.csv").write_text("1,2,3\n")
    with pytest.raises(ConfigError, match="csv"):
        trajectory_from_config(
            {"kind": "polyline", "csv": "w.csv", "waypoints": [[0, 0, 0]]}, base_dir=tmp_path
        )


def test_registry_is_read_only() -> None:
    with pytest.raises(TypeError):
        cast(Any, TRAJECTORIES)["x"] = Circle
