"""Figures 8-10 (run/report.draw_figures): labels of repeated poses, the tank
read from the run folder, and the three files drawn from a run's logs."""

from __future__ import annotations

import json
import math
import os

from run.report import pose_labels, read_tank


def test_repeated_poses_share_one_label():
    # five_pose: poses 2 and 4 are at the same place with different headings
    poses = [(2.13, -2.13, 0.0), (2.13, 0.0, 0.0), (2.13, 2.13, 0.0), (2.13, 0.0, math.pi / 6), (-2.74, -2.13, 0.0)]
    assert pose_labels(poses) == [(2.13, -2.13, "1"), (2.13, 0.0, "2, 4"), (2.13, 2.13, "3"), (-2.74, -2.13, "5")]
    assert pose_labels([(0.0, 0.0, 0.0), (0.0, 0.04, 0.0), (0.0, 0.2, 0.0)]) == [(0.0, 0.0, "1, 2"), (0.0, 0.2, "3")]


def test_tank_from_the_run_folder(tmp_path):
    assert read_tank(str(tmp_path)) is None
    tank = {"x_min_m": -3.0, "x_max_m": 3.0, "y_min_m": -2.0, "y_max_m": 2.0, "cylinder_radius_m": 0.25}
    with open(os.path.join(tmp_path, "scenario.json"), "w", encoding="utf-8") as fh:
        json.dump({"resolved": {"tank": tank}}, fh)
    assert read_tank(str(tmp_path)) == tank


def test_figures_drawn_with_the_tank_and_phase_marks(tmp_path):
    from run.report import draw_figures
    tank = {"x_min_m": -3.0, "x_max_m": 3.0, "y_min_m": -2.0, "y_max_m": 2.0, "cylinder_radius_m": 0.25}
    with open(os.path.join(tmp_path, "scenario.json"), "w", encoding="utf-8") as fh:
        json.dump({"resolved": {"tank": tank}}, fh)
    tele = [{"t": 0.1 * k, "X": -2 + 0.01 * k, "Y": 0.0, "X_hat": -2 + 0.01 * k, "Y_hat": 0.0,
             "v_ls": 1.0, "v_rs": 1.0} for k in range(100)]
    fixes = [{"t_detect": 5.0, "X_v": -1.5, "Y_v": 0.0}]
    summary = {"mission": "m", "phases": [
        {"name": "dive", "t_start": 0.0}, {"name": "pose1", "t_start": 4.0, "pose": [1.0, 0.0, 0.0]}]}
    draw_figures(str(tmp_path), tele, fixes, summary)
    for name in ("fig8_poses.png", "fig9_position.png", "fig10_control.png"):
        assert os.path.getsize(os.path.join(tmp_path, name)) > 5000


def test_campaign_histograms_count_whole_runs():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tools.campaign import draw_hist
    fig, ax = plt.subplots()
    draw_hist(ax, [1.0, 2.5, 2.6, None])         # three runs (a None is no run's value)
    ax.figure.canvas.draw()
    ticks = [t for t in ax.get_yticks() if ax.get_ylim()[0] <= t <= ax.get_ylim()[1]]
    assert ticks and all(float(t).is_integer() for t in ticks), ticks
    assert sum(p.get_height() for p in ax.patches) == 3
    plt.close(fig)
