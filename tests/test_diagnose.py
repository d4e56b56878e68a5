"""`gears diagnose`: the interaction phases of a distance curve."""

from __future__ import annotations

import numpy as np

from gears.diagnose import interaction_phases


def test_phases_of_an_approach_grasp_and_release():
    d = np.array([0.10, 0.05, 0.021, 0.02, 0.01, 0.004, 0.0, 0.006, -0.001, 0.003, 0.01, 0.05])
    assert interaction_phases(d).tolist() == [
        "approach", "approach", "approach", "closing", "closing",
        "holding", "holding", "holding", "holding", "holding",   # a gap between held frames is holding
        "release", "release"]


def test_a_segment_that_never_holds_is_approach_and_closing():
    assert interaction_phases(np.array([0.03, 0.015, 0.006, 0.025])).tolist() == [
        "approach", "closing", "closing", "approach"]


def test_surface_normals_of_a_sphere_point_away_from_its_centre():
    import trimesh

    from gears.diagnose import surface_normals
    from pipeline.geometry.object_field import ObjectField

    field = ObjectField(trimesh.creation.icosphere(subdivisions=5, radius=0.05))
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(50, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    points = dirs * rng.uniform(0.045, 0.06, size=(50, 1))   # inside, on and outside the surface
    normals = surface_normals(field, points)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    assert np.einsum("ij,ij->i", normals, dirs).min() > 0.999


def test_normal_tangential_split_of_known_vectors():
    from gears.diagnose import normal_tangential

    normal = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.6, 0.8, 0.0]])
    error = np.array([[3.0, 4.0, -2.0], [0.0, 0.0, 5.0], [0.8, -0.6, 1.0]])
    along, across = normal_tangential(error, normal)
    assert np.allclose(along, [2.0, 5.0, 0.0]) and np.allclose(across, [5.0, 0.0, np.sqrt(2.0)])
    assert np.allclose(along ** 2 + across ** 2, (error ** 2).sum(1))


def test_distance_table_means_and_shares_of_the_bands():
    import pandas as pd

    from gears.diagnose import DISTANCE_BANDS, distance_table

    bands = [b for b, _, _ in DISTANCE_BANDS]
    # two frames of one variant: band joint counts and error sums (mm)
    rows = pd.DataFrame({"variant": ["full", "full"],
                         f"{bands[0]} joints": [2, 0], f"{bands[0]} error sum": [10.0, 0.0],
                         f"{bands[1]} joints": [3, 5], f"{bands[1]} error sum": [30.0, 50.0],
                         f"{bands[2]} joints": [15, 15], f"{bands[2]} error sum": [60.0, 50.0]})
    table = distance_table(rows)
    assert table.loc[(bands[0], "full")].tolist() == [2, 5.0, 0.05]
    assert table.loc[(bands[1], "full")].tolist() == [8, 10.0, 0.4]
    assert table.loc[(bands[2], "full")].tolist() == [30, 3.67, 0.55]
