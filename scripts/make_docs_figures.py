"""Make the pictures of the tutorials (docs/img/tutorial_*.png) from this code.

    acslam make-docs-figures [--out docs/img]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from acslam_gym.scripts import _parsers  # noqa: E402
from acslam_gym.scripts._run import command  # noqa: E402

from acslam_gym.explore import ExploreParams, create_frontiers, field_on_grid  # noqa: E402
from acslam_gym.lidar import Lidar, LidarParams  # noqa: E402
from acslam_gym.maps import get_map  # noqa: E402
from acslam_gym.slam import SLAMParams, make_filter  # noqa: E402
from acslam_gym.slam.log import run_filter_on_log  # noqa: E402


def _draw_map(ax, spec) -> None:
    for x0, y0, x1, y1 in spec.walls:
        ax.plot([x0, x1], [y0, y1], "k-", lw=2)
    for x, y, r in spec.landmarks:
        ax.add_patch(plt.Circle((x, y), r, color="saddlebrown"))
    ax.set_aspect("equal")
    ax.set_xlim(-0.1, spec.size[0] + 0.1)
    ax.set_ylim(-0.1, spec.size[1] + 0.1)


def frontiers_figure(path: Path) -> None:
    """Fig. 5 on the small room: the five frontier beams, and four when one is blocked."""
    lidar = Lidar(LidarParams.noiseless())
    params = ExploreParams.paper(max_range=lidar.params.max_range)
    fig, axes = plt.subplots(1, 2, figsize=(9, 4.5))
    for ax, spec, pose, title in (
        (axes[0], get_map("empty_room"), np.array([1.5, 0.45, np.pi / 2]),
         "nothing in range: five frontiers"),
        (axes[1], get_map("small_room"), np.array([1.45, 0.45, np.pi / 2]),
         "a landmark blocks the 45-degree beam: four"),
    ):
        ranges, _, _ = lidar.scan(pose, spec.walls, spec.landmarks)
        fr = create_frontiers(pose, ranges, lidar.angles, lidar.params.max_range, params)
        _draw_map(ax, spec)
        a = pose[2] + lidar.angles
        ends = pose[:2] + ranges[:, None] * np.column_stack([np.cos(a), np.sin(a)])
        for e in ends[::4]:
            ax.plot([pose[0], e[0]], [pose[1], e[1]], color="cornflowerblue", lw=0.5)
        ax.add_patch(plt.Circle(pose[:2], 0.25, color="royalblue"))
        ax.plot(fr[:, 0], fr[:, 1], "o", color="red", ms=9, label=f"{len(fr)} frontiers")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def field_figure(path: Path) -> None:
    """Eq. 17-22 around the robot (the vector plot of Fig. 18)."""
    spec = get_map("small_room")
    params = ExploreParams.paper()
    goal = np.array([2.4, 2.4])
    X, Y, U, V = field_on_grid((1.5, 1.5), 1.3, 17, goal, spec.landmarks[:, :2], params)
    mag = np.hypot(U, V)
    fig, ax = plt.subplots(figsize=(5.5, 5))
    _draw_map(ax, spec)
    # unit arrows coloured by the field's magnitude (m/s): the capped repulsion is long
    q = ax.quiver(X, Y, U / np.maximum(mag, 1e-9), V / np.maximum(mag, 1e-9), mag,
                  angles="xy", scale_units="xy", scale=7, width=0.004, cmap="viridis")
    fig.colorbar(q, ax=ax, shrink=0.8, label="|field| (m/s)")
    ax.plot(*goal, "o", color="green", ms=12, label="goal (a frontier)")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("attraction to the goal + repulsion from the landmarks", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def slam_figure(path: Path) -> None:
    """Tutorial 1: dead reckoning and the four filters on its recorded Case I log (error per
    step and population); the same log and seeds as the tutorial's code."""
    from acslam_gym.envs.recording import record_tour

    log = record_tour("case1", noise="paper", seed=1, steps=700)
    poses = [log.initial_pose()]
    for dx, dy, dth in log.odometry:  # Eq. 3 without noise: the odometry alone
        x, y, th = poses[-1]
        c, s = np.cos(th), np.sin(th)
        poses.append([x + c * dx - s * dy, y + s * dx + c * dy, th + dth])
    dead_reckoning = np.hypot(*(np.array(poses)[:, :2] - log.true_poses[:, :2]).T)
    fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    ax[0].plot(100 * dead_reckoning, "k--", lw=1, label="dead reckoning")
    # CESLAM dotted: on this log it is bit-identical to FastSLAM 2.0 (Tutorial 1 says why)
    for name, style in (("fastslam1", "-"), ("fastslam2", "-"), ("ceslam", ":"),
                        ("acslam", "-")):
        res = run_filter_on_log(make_filter(name, SLAMParams.paper(),
                                            rng=np.random.default_rng(0)), log)
        err = np.hypot(*(res.best[:, :2] - log.true_poses[:, :2]).T)
        ax[0].plot(100 * err, style, label=name, lw=1.2 if style == ":" else 1)
        ax[1].plot(res.n_particles, style, label=name, lw=1)
    ax[0].set_ylabel("position error (cm = px)")
    ax[1].set_ylabel("particles")
    ax[1].set_xlabel("step (0.1 s)")
    ax[0].legend(fontsize=8, ncol=5)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("make_docs_figures", argv)
    return command("make-docs-figures", lambda: run(args), args.out)


def run(args: argparse.Namespace) -> int:
    """Draw the three pictures into ``--out``."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    frontiers_figure(out / "tutorial_frontiers.png")
    field_figure(out / "tutorial_field.png")
    slam_figure(out / "tutorial_slam.png")
    print(f"wrote tutorial_frontiers.png, tutorial_field.png, tutorial_slam.png to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
