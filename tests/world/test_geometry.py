"""Laser rays and clearances (hgam_fly/world/geometry.py), against shapes placed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgam_fly.world.geometry import (
    beam_directions,
    box_signed_distance,
    cast_lasers,
    clearance,
    ray_box,
    ray_circle,
    ray_walls,
)

W, H = 16.0, 16.0
NO_CYL = np.zeros((0, 3))
NO_BOX = np.zeros((0, 4))
NO_MASK = np.zeros(0, dtype=bool)


# --- ray_circle ----------------------------------------------------------------------------------

def test_ray_along_the_axis_hits_a_circle_at_centre_distance_minus_radius():
    # from the origin along +x to the circle centred (5, 0) with r = 1: surface at x = 4
    assert ray_circle(0.0, 0.0, 1.0, 0.0, 5.0, 0.0, 1.0) == pytest.approx(4.0)


def test_ray_hits_an_offset_circle_where_the_chord_begins():
    # circle (5, 0.6), r = 1: (x - 5)^2 + 0.6^2 = 1 -> x = 5 - 0.8 = 4.2
    assert ray_circle(0.0, 0.0, 1.0, 0.0, 5.0, 0.6, 1.0) == pytest.approx(4.2)


def test_diagonal_ray_hits_a_circle_on_its_line():
    # direction (0.6, 0.8) points straight at (6, 8), 10 away; r = 5 -> 10 - 5 = 5
    assert ray_circle(0.0, 0.0, 0.6, 0.8, 6.0, 8.0, 5.0) == pytest.approx(5.0)


def test_a_tangent_ray_touches_the_circle():
    # circle (5, 1), r = 1 grazes the x axis at (5, 0)
    assert ray_circle(0.0, 0.0, 1.0, 0.0, 5.0, 1.0, 1.0) == pytest.approx(5.0)


def test_ray_passing_beside_or_away_from_a_circle_misses():
    assert ray_circle(0.0, 0.0, 1.0, 0.0, 5.0, 2.0, 1.0) == math.inf   # passes 1 unit above the top
    assert ray_circle(0.0, 0.0, 1.0, 0.0, -5.0, 0.0, 1.0) == math.inf  # circle behind the ray


def test_a_point_inside_a_circle_sees_it_at_distance_zero():
    assert ray_circle(5.2, 0.0, 1.0, 0.0, 5.0, 0.0, 1.0) == 0.0


# --- ray_box -------------------------------------------------------------------------------------

def test_ray_along_x_hits_the_near_face_of_a_box():
    # box centred (5, 0), half sizes (1, 1): near face at x = 4
    assert ray_box(0.0, 0.0, 1.0, 0.0, 5.0, 0.0, 1.0, 1.0) == pytest.approx(4.0)


def test_ray_along_y_hits_the_near_face_of_a_box():
    # box centred (0, 5), half sizes (2, 1): near face at y = 4
    assert ray_box(0.0, 0.0, 0.0, 1.0, 0.0, 5.0, 2.0, 1.0) == pytest.approx(4.0)


def test_diagonal_ray_enters_a_box_where_both_slabs_overlap():
    # direction (0.6, 0.8), box centred (6, 8), half sizes (1, 1):
    # x slab t in [5/0.6, 7/0.6] = [8.33, 11.67], y slab t in [7/0.8, 9/0.8] = [8.75, 11.25]
    # -> enters at t = 8.75, through the bottom face y = 7 at x = 5.25
    assert ray_box(0.0, 0.0, 0.6, 0.8, 6.0, 8.0, 1.0, 1.0) == pytest.approx(8.75)


def test_ray_along_a_face_line_of_a_box_touches_it():
    # y = 1 is the top face line of the box centred (5, 0) with hy = 1
    assert ray_box(0.0, 1.0, 1.0, 0.0, 5.0, 0.0, 1.0, 1.0) == pytest.approx(4.0)


def test_ray_passing_beside_or_away_from_a_box_misses():
    assert ray_box(0.0, 0.0, 1.0, 0.0, 5.0, 3.0, 1.0, 1.0) == math.inf   # box spans y 2..4
    assert ray_box(0.0, 0.0, 1.0, 0.0, -5.0, 0.0, 1.0, 1.0) == math.inf  # box behind the ray


def test_a_point_inside_a_box_sees_it_at_distance_zero():
    assert ray_box(5.5, 0.5, 1.0, 0.0, 5.0, 0.0, 1.0, 1.0) == 0.0


# --- ray_walls -----------------------------------------------------------------------------------

@pytest.mark.parametrize(
    ("dx", "dy", "expected"),
    [
        (1.0, 0.0, 12.0),   # to x = 16
        (-1.0, 0.0, 4.0),   # to x = 0
        (0.0, 1.0, 8.0),    # to y = 16
        (0.0, -1.0, 8.0),   # to y = 0
        (0.6, 0.8, 10.0),   # x wall at 12 / 0.6 = 20, y wall at 8 / 0.8 = 10: the y wall is first
    ],
)
def test_ray_from_inside_reaches_the_first_wall(dx, dy, expected):
    assert ray_walls(4.0, 8.0, dx, dy, W, H) == pytest.approx(expected)


# --- cast_lasers ---------------------------------------------------------------------------------

def test_beam_zero_points_along_plus_x_and_beams_go_counter_clockwise():
    dirs = beam_directions(4)
    np.testing.assert_allclose(dirs, [[1, 0], [0, 1], [-1, 0], [0, -1]], atol=1e-12)


def test_lasers_see_a_cylinder_a_box_and_are_clipped_at_their_range():
    # UAV at (8, 8); cylinder (11, 8, r 1) to the east, box (8, 4, half 1 x 1) to the south.
    dirs = beam_directions(4)
    cyl = np.array([[11.0, 8.0, 1.0]])
    box = np.array([[8.0, 4.0, 1.0, 1.0]])
    on = np.ones(1, dtype=bool)
    out = np.zeros(4)
    cast_lasers(8.0, 8.0, dirs, cyl, on, box, on, W, H, 4.0, out)
    # east: cylinder surface at x = 10 -> 2;  north: wall at 8 clipped to 4;
    # west: wall at 8 clipped to 4;  south: box top face y = 5 -> 3
    np.testing.assert_allclose(out, [2.0, 4.0, 4.0, 3.0], atol=1e-12)


def test_lasers_ignore_inactive_obstacles():
    dirs = beam_directions(4)
    cyl = np.array([[11.0, 8.0, 1.0]])
    box = np.array([[8.0, 4.0, 1.0, 1.0]])
    off = np.zeros(1, dtype=bool)
    out = np.zeros(4)
    cast_lasers(8.0, 8.0, dirs, cyl, off, box, off, W, H, 10.0, out)
    # only walls remain, 8 away in every direction (range 10 does not clip)
    np.testing.assert_allclose(out, [8.0, 8.0, 8.0, 8.0], atol=1e-12)


def test_lasers_see_the_nearest_of_a_wall_and_an_obstacle():
    dirs = beam_directions(4)
    # UAV at (1, 8): west wall 1 away; a cylinder (4, 8, r 1) east, 2 away
    cyl = np.array([[4.0, 8.0, 1.0]])
    on = np.ones(1, dtype=bool)
    out = np.zeros(4)
    cast_lasers(1.0, 8.0, dirs, cyl, on, NO_BOX, NO_MASK, W, H, 4.0, out)
    np.testing.assert_allclose(out, [2.0, 4.0, 1.0, 4.0], atol=1e-12)


# --- clearance -----------------------------------------------------------------------------------

def test_clearance_in_an_empty_workspace_is_the_nearest_wall():
    assert clearance(1.0, 8.0, NO_CYL, NO_MASK, NO_BOX, NO_MASK, W, H) == pytest.approx(1.0)
    assert clearance(8.0, 15.5, NO_CYL, NO_MASK, NO_BOX, NO_MASK, W, H) == pytest.approx(0.5)


def test_clearance_is_the_nearest_obstacle_surface_when_closer_than_the_walls():
    cyl = np.array([[11.0, 8.0, 1.0]])   # surface 3 - 1 = 2 away
    box = np.array([[8.0, 4.0, 1.0, 1.0]])  # top face y = 5, 3 away
    on = np.ones(1, dtype=bool)
    assert clearance(8.0, 8.0, cyl, on, box, on, W, H) == pytest.approx(2.0)
    assert clearance(8.0, 8.0, cyl, ~on, box, on, W, H) == pytest.approx(3.0)


def test_clearance_to_a_box_corner_is_euclidean():
    # (10, 7) against the box (8, 4, 1, 1): nearest point is the corner (9, 5), offsets (1, 2)
    box = np.array([[8.0, 4.0, 1.0, 1.0]])
    on = np.ones(1, dtype=bool)
    assert clearance(10.0, 7.0, NO_CYL, NO_MASK, box, on, W, H) == pytest.approx(math.sqrt(5.0))


def test_clearance_is_negative_inside_an_obstacle():
    box = np.array([[8.0, 4.0, 1.0, 1.0]])
    cyl = np.array([[11.0, 8.0, 1.0]])
    on = np.ones(1, dtype=bool)
    assert box_signed_distance(8.0, 4.0, 8.0, 4.0, 1.0, 1.0) == pytest.approx(-1.0)
    assert clearance(8.0, 4.0, NO_CYL, NO_MASK, box, on, W, H) == pytest.approx(-1.0)
    assert clearance(11.5, 8.0, cyl, on, NO_BOX, NO_MASK, W, H) == pytest.approx(-0.5)


def test_the_interpreted_clearance_is_the_compiled_one_bit_for_bit():
    # the mission world runs it from its Python source (world.step.light_rules): inside obstacles,
    # between them and outside the walls, the same float to the last bit (Python's x ** 2 is pow,
    # one ulp off x * x for one square in a thousand; numba's is x * x)
    from hgam_fly.compiling import interpreted
    from hgam_fly.world.geometry import obstacle_distance

    near, gap = interpreted(obstacle_distance), interpreted(clearance)
    rng = np.random.default_rng(3)
    all_on = np.ones(4, bool)
    for _ in range(4000):
        cyl = rng.uniform(0.0, W, (4, 3))
        box = rng.uniform(0.0, W, (3, 4))
        cyl_on, box_on = rng.random(4) < 0.7, rng.random(3) < 0.7
        px, py = rng.uniform(-2.0, W + 2.0, 2)
        assert near(px, py, cyl, all_on, NO_BOX, NO_MASK) == obstacle_distance(px, py, cyl, all_on, NO_BOX, NO_MASK)
        assert gap(px, py, cyl, cyl_on, box, box_on, W, H) == clearance(px, py, cyl, cyl_on, box, box_on, W, H)
