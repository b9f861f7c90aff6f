"""The scripted explorer on the real robot (Pioneer 3-DX + SICK LMS100), or on its emulators.

    acslam real --robot-port /dev/ttyUSB0 --laser-host 192.168.0.1 \\
        [--laser-port 2111] [--dialect cola-a] [--seconds 120] [--max-steps 5000] [--out runs/real]
    acslam real --emulate [--map case1] [--seconds 60] [--out runs/real-emulated]
    acslam real ...                      (the same command)

The paper's explorer (:class:`acslam_gym.agents.explorer.FrontierExplorer`) drives
``ACSLAMExploreReal-v0`` (the robot and the laser through the SLAM observation layer, the
observation of ``ACSLAMExplore-v0``) in wall-clock time, 0.1 s per step, until the
explorer reports no frontier left, ``--max-steps``, ``--seconds`` (counted from the end
of the connection set-up), Ctrl-C or a device failure. ``--robot-port`` is a serial device
or ``socket://host:port`` (the vendor simulator listens on 8101). There is no default
device: ``--robot-port`` and ``--laser-host`` are required unless ``--emulate``. A device
that does not answer ends the run with the device, its address and the reason (no such
port, permission denied, port busy, not a serial port, connection refused, timeout, unknown
host, unreachable) in the summary's ``error``; ``final.png`` is written only when the
devices answered.

With ``--emulate`` nothing leaves the machine: a fake Pioneer (ARCOS over TCP) and a fake
LMS100 (SOPAS, ``--dialect``) run on 127.0.0.1, both driven by the pymunk world of
``--map`` (:class:`acslam_gym.envs.real.sim_world.SimulatorWorld`); the SLAM frame is the map's
frame (the estimate starts at the map's start pose), so the report can compare with the truth.

Writes to ``--out``:

* ``summary.json``: steps, wall time, step rate, path length from odometry, mean
  particles, landmarks mapped, scans and SIPs received and their rates, laser reconnects,
  stall onsets, battery, the explorer's counters, the stop reason (``exploration_done``,
  ``max_steps``, ``time_limit``, ``interrupted``, ``error``) and the error if any, the
  command and the machine; with ``--emulate`` also the truth: final pose error, mean
  localisation error, true path length, coverage of the emulated world, map error, and
  whether the fake robot received a stop command after its last motion command;
* ``final.png`` (once connected): the estimated map (landmarks as red rings), the
  estimated path (blue), the odometry-only path (orange, dashed), the particles (green),
  the last scan (grey dots) and the frontiers left (red crosses); with ``--emulate`` the
  true walls, landmarks and path in black / pink underneath.

The summary is also printed. Exit code 0, 130 after Ctrl-C / SIGTERM, 1 after a device
failure (the summary is written in every case).

SAFETY: read this before running on real hardware.

* Keep the robot's e-stop (the red button on the Pioneer, or a wireless e-stop) within
  reach, and a person watching the robot, for the whole run. Try ``--emulate`` first, then
  with the wheels off the ground.
* Speed caps: the action is scaled by ``--v-max`` (default 0.4 m/s) and ``--omega-max``
  (1.5 rad/s); no command can exceed them. On hardware this command refuses more than
  0.75 m/s or 2.0 rad/s; start lower (``--v-max 0.2``) in a new place.
* The explorer sees only the laser's plane, 180 degrees ahead, 1.10 m: nothing behind the
  robot, nothing below or above the scan plane (stairs, drop-offs, table tops, glass). Fence
  such places off. Bumpers are not used; the stall flag is only reported.
* Check the battery (above 12 V; the client warns below 11.75 V), the laser mount (centred,
  facing forward, or give ``--laser-pose``) and that the laser answers before driving.
* Stopping: Ctrl-C or SIGTERM sends STOP, zero velocities and ENABLE 0 (motors disabled),
  as does any error inside the env; ``--seconds`` bounds the run. If the process dies
  anyway, the client's thread dies with it and the robot's own watchdog stops it 2 s after
  the last packet.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from acslam_gym.agents.explorer import FrontierExplorer, run_episode
from acslam_gym.envs.real.emulation import Emulation
from acslam_gym.envs.real.env import FACTORY_LASER_HOST, USUAL_ROBOT_PORT
from acslam_gym.envs.real.errors import RealRobotError
from acslam_gym.envs.real.world import locked
from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line, fmt_value, machine_info, out_dir, write_json
from acslam_gym.scripts._run import signals_as_interrupt

import acslam_gym  # noqa: F401  (registers the env ids)

log = logging.getLogger("acslam_gym.scripts.real")

#: Speed limits this command accepts on real hardware.
SAFE_V_MAX = 0.75
SAFE_OMEGA_MAX = 2.0


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("real")


def check_args(args: argparse.Namespace) -> None:
    """Raise ValueError for options out of range (and unsafe speeds on hardware)."""
    if args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.emulate and (args.robot_port is not None or args.laser_host is not None):
        raise ValueError("--emulate runs on loopback emulators; leave out --robot-port and "
                         "--laser-host")
    if not args.emulate:
        missing = [o for o, v in (("--robot-port", args.robot_port),
                                  ("--laser-host", args.laser_host)) if v is None]
        if missing:
            raise ValueError(f"the real robot needs {' and '.join(missing)} (e.g. --robot-port "
                             f"{USUAL_ROBOT_PORT} --laser-host {FACTORY_LASER_HOST}), or "
                             "--emulate for the loopback emulators")
    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise ValueError(f"--seconds must be > 0, got {args.seconds}")
    if not (args.v_max > 0 and args.omega_max > 0):
        raise ValueError(f"--v-max and --omega-max must be > 0, got {args.v_max}, "
                         f"{args.omega_max}")
    if not args.emulate and (args.v_max > SAFE_V_MAX or args.omega_max > SAFE_OMEGA_MAX):
        raise ValueError(f"on real hardware --v-max must be <= {SAFE_V_MAX} m/s and "
                         f"--omega-max <= {SAFE_OMEGA_MAX} rad/s, got {args.v_max}, "
                         f"{args.omega_max}")


@contextlib.contextmanager
def emulation(args: argparse.Namespace) -> Iterator[Emulation]:
    """Start the fake Pioneer and the fake LMS100 on the pymunk world of ``args.map``."""
    rig = Emulation.start(args.map, args.dialect, seed=args.seed)
    try:
        yield rig
    finally:
        rig.stop()


@dataclass
class Trace:
    """What the run recorded per step (for the summary and the picture)."""

    est: list[np.ndarray] = field(default_factory=list)
    odo: list[np.ndarray] = field(default_factory=list)
    true: list[tuple[float, float, float]] = field(default_factory=list)
    particles: list[float] = field(default_factory=list)
    pose_error: list[float] = field(default_factory=list)


def _odo_in_slam_frame(start: np.ndarray, odo_pose: np.ndarray) -> np.ndarray:
    """Dead reckoning: the odometry pose (zeroed at reset) drawn from the SLAM start pose."""
    c, s = math.cos(start[2]), math.sin(start[2])
    return np.array([start[0] + c * odo_pose[0] - s * odo_pose[1],
                     start[1] + s * odo_pose[0] + c * odo_pose[1]])


def env_kwargs(args: argparse.Namespace, rig: Emulation | None) -> dict[str, Any]:
    """Arguments of ``gym.make("ACSLAMExploreReal-v0", ...)`` for these options."""
    kw: dict[str, Any] = dict(
        filter=args.filter, dialect=args.dialect, baudrate=args.baudrate,
        control_period=args.control_period, v_max=args.v_max, omega_max=args.omega_max,
        laser_pose=tuple(args.laser_pose), sensor_timeout=args.sensor_timeout,
    )
    if rig is not None:
        host, port = rig.laser.address
        spec = rig.world.spec
        kw.update(robot_port=rig.robot.url, laser_host=host, laser_port=port,
                  arena_size=spec.size, start_pose=spec.start_pose, laser_ready_timeout=5.0)
    else:
        kw.update(robot_port=args.robot_port, laser_host=args.laser_host,
                  laser_port=args.laser_port)
    if args.arena is not None:
        kw["arena_size"] = tuple(args.arena)
        if rig is None:
            kw["start_pose"] = (0.5 * args.arena[0], 0.5 * args.arena[1], 0.0)
    return kw


def explore(env: gym.Env, explorer: FrontierExplorer, args: argparse.Namespace,
            rig: Emulation | None) -> dict[str, Any]:
    """The control loop, on the scripts' shared episode loop
    (:func:`acslam_gym.agents.explorer.run_episode` with the step / time budget as its
    ``stop`` hook); returns what the summary needs (never raises for device errors, Ctrl-C
    or SIGTERM: they end the run with a stop reason)."""
    trace = Trace()
    res: dict[str, Any] = {"steps": 0, "stop_reason": None, "error": None, "info": {},
                           "obs": None, "connect_time_s": None, "wall_time_s": 0.0,
                           "cpu_time_s": 0.0, "policy_time_s": 0.0, "trace": trace}
    base = env.unwrapped
    cov = rig.world.world.coverage if rig is not None else None
    if cov is not None and (cov.angles.shape != base.beam_angles.shape
                            or not np.allclose(cov.angles, base.beam_angles)
                            or cov.max_range != base.max_range):
        cov = None  # the env's scan geometry is not the emulated LRF's: no true coverage
    res["true_coverage"] = None
    truth = locked(rig.world) if rig is not None else None
    start = np.zeros(3)

    def record(obs: dict[str, Any], info: dict[str, Any]) -> None:
        res["obs"], res["info"] = obs, info
        trace.est.append(np.asarray(info["est_pose"], dtype=np.float64).copy())
        trace.odo.append(_odo_in_slam_frame(start, info["odometry_pose"]))
        trace.particles.append(float(info["n_particles"]))
        if truth is not None:
            pose = truth.pose()
            trace.true.append(pose)
            trace.pose_error.append(float(np.hypot(pose[0] - info["est_pose"][0],
                                                   pose[1] - info["est_pose"][1])))
            if cov is not None:
                cov.update(np.array(pose), np.asarray(obs["scan"], dtype=np.float64))

    def on_reset(obs: dict[str, Any], info: dict[str, Any]) -> None:
        res["connect_time_s"] = time.perf_counter() - t_connect
        start[:] = np.asarray(info["start_pose"], dtype=np.float64)
        record(obs, info)

    def after_step(step: int, obs: dict[str, Any], info: dict[str, Any]) -> None:
        record(obs, info)
        if step == 1 or step % 50 == 0:  # the first step shows the loop is running
            log.info("step %d  t %.1f s  scans %.1f Hz  particles %d  landmarks %d  "
                     "battery %.1f V", step, info["sim_time"], info["scan_rate_hz"],
                     info["n_particles"], info["n_est_landmarks"], info["battery_v"])

    def budget(steps: int, elapsed_s: float) -> str | None:
        if steps >= args.max_steps:
            return "max_steps"
        if elapsed_s >= args.seconds:
            return "time_limit"
        return None

    t_connect = time.perf_counter()
    try:
        ep = run_episode(env, explorer, seed=args.seed, on_reset=on_reset, callback=after_step,
                         stop=budget, catch_interrupt=True, catch=(RealRobotError,))
        res.update(steps=ep.steps, wall_time_s=ep.wall_time_s, cpu_time_s=ep.cpu_time_s,
                   policy_time_s=ep.policy_time_s, error=ep.error)
        if ep.interrupted is not None:
            res["stop_reason"] = "interrupted"
        elif ep.error is not None:
            res["stop_reason"] = "error"
        elif ep.stop_reason is not None:
            res["stop_reason"] = ep.stop_reason
        elif ep.done:
            res["stop_reason"] = "exploration_done"
    except KeyboardInterrupt:  # during the connection (the env's reset)
        res["stop_reason"] = "interrupted"
    except RealRobotError as e:  # a device that did not answer the connection
        res["stop_reason"] = "error"
        res["error"] = f"{type(e).__name__}: {e}"
    finally:
        env.close()  # stop, motors off, links closed
    if res["stop_reason"] == "interrupted":
        log.warning("interrupted: stopping the robot")
    elif res["stop_reason"] == "error":
        log.error("device failure: %s", res["error"])
    if cov is not None:
        res["true_coverage"] = float(cov.fraction)
    return res


def _nanmean(values: list[float]) -> float | None:
    a = np.asarray(values, dtype=np.float64)
    return float(np.nanmean(a)) if a.size and np.any(np.isfinite(a)) else None


def summarise(res: dict[str, Any], args: argparse.Namespace, explorer: FrontierExplorer,
              rig: Emulation | None, landmarks: np.ndarray) -> dict[str, Any]:
    """The summary.json content of a run (the demo's keys where they mean the same)."""
    info, trace = res["info"], res["trace"]
    st = explorer.state
    steps, wall = res["steps"], res["wall_time_s"]
    s: dict[str, Any] = {
        "mode": "emulate" if rig is not None else "real",
        "map": str(args.map) if rig is not None else None,
        "robot_port": args.robot_port if rig is None else rig.robot.url,
        "laser": (f"{args.laser_host}:{args.laser_port}" if rig is None
                  else "{}:{}".format(*rig.laser.address)),
        "dialect": args.dialect,
        "seed": args.seed,
        "filter": args.filter,
        "policy": "FrontierExplorer",
        "stop_reason": res["stop_reason"],
        "error": res["error"],
        "steps": steps,
        "connect_time_s": res["connect_time_s"],
        "wall_time_s": wall,
        "cpu_time_s": res["cpu_time_s"],
        "policy_time_s": res["policy_time_s"],
        "step_rate_hz": steps / wall if wall > 0 else None,
        "path_length_m": info.get("path_length"),
        "mean_particles": _nanmean(trace.particles),
        "final_particles": info.get("n_particles"),
        "estimated_landmarks": int(len(landmarks)),
        "scans_received": info.get("scans_received"),
        "scan_rate_hz": info.get("scan_rate_hz"),
        "scans_skipped": info.get("scans_skipped"),
        "sips_received": info.get("sips_received"),
        "sip_rate_hz": info.get("sip_rate_hz"),
        "laser_reconnects": info.get("laser_reconnects"),
        "overruns": info.get("overruns"),
        "collisions": info.get("collisions"),
        "battery_v": info.get("battery_v"),
        "exploration_done": bool(explorer.done),
        "frontiers_left": 0 if st is None else int(len(st.frontiers)),
        "frontiers_given_up": 0 if st is None else int(st.n_given_up),
        "frontier_updates": 0 if st is None else int(st.n_updates),
        "final_est_pose": info.get("est_pose"),
        "final_odometry_pose": info.get("odometry_pose"),
        "coverage": None,
        "true_landmarks": None,
        "map_error_m": None,
        "mean_pose_error_m": None,
    }
    if rig is not None:
        spec = rig.world.spec
        true = rig.world.pose()
        s["true_final_pose"] = list(true)
        est = info.get("est_pose")
        s["final_pose_error_m"] = (float(np.hypot(true[0] - est[0], true[1] - est[1]))
                                   if est is not None else None)
        s["mean_pose_error_m"] = _nanmean(trace.pose_error)
        s["true_path_length_m"] = float(rig.world.world.path_length)
        s["coverage"] = res["true_coverage"]
        s["true_landmarks"] = spec.n_landmarks
        if len(landmarks) and spec.n_landmarks:
            t = spec.landmarks[:, :2]
            d = np.hypot(landmarks[:, None, 0] - t[None, :, 0],
                         landmarks[:, None, 1] - t[None, :, 1])
            s["map_error_m"] = float(d.min(axis=1).mean())
        s["robot_stopped_after_motion"] = rig.robot.stopped_after_motion()
    s["command"] = command_line()
    s["machine"] = machine_info()
    return s


def plot_final(path: Path, res: dict[str, Any], summary: dict[str, Any],
               explorer: FrontierExplorer, rig: Emulation | None, landmarks: np.ndarray,
               particles: np.ndarray | None, beam_angles: np.ndarray, max_range: float) -> None:
    """final.png: the estimated map and path (and the emulated truth), matplotlib Agg."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    trace = res["trace"]
    fig = Figure(figsize=(7.0, 7.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    if rig is not None:
        spec = rig.world.spec
        for x0, y0, x1, y1 in spec.walls:
            ax.plot([x0, x1], [y0, y1], color="black", lw=1.5)
        for x, y, r in spec.landmarks:
            ax.add_patch(_circle((x, y), r, color="black", fill=True, alpha=0.6))
        if trace.true:
            tp = np.asarray(trace.true)
            ax.plot(tp[:, 0], tp[:, 1], color="hotpink", lw=0.9, label="true path", zorder=4)
    if trace.odo:
        op = np.asarray(trace.odo)
        ax.plot(op[:, 0], op[:, 1], color="orange", lw=1.0, ls="--", label="odometry")
    if trace.est:
        ep = np.asarray(trace.est)
        ax.plot(ep[:, 0], ep[:, 1], color="tab:blue", lw=1.4, label="SLAM estimate")
        x, y, th = ep[-1]
        ax.annotate("", xy=(x + 0.25 * math.cos(th), y + 0.25 * math.sin(th)), xytext=(x, y),
                    arrowprops={"arrowstyle": "->", "color": "tab:blue"})
        obs = res["obs"]
        if obs is not None:
            r = np.asarray(obs["scan"], dtype=np.float64)
            hit = r < max_range - 1e-6
            a = th + beam_angles[hit]
            ax.scatter(x + r[hit] * np.cos(a), y + r[hit] * np.sin(a), s=3, color="grey",
                       label="last scan")
    if particles is not None and len(particles):
        ax.scatter(particles[:, 0], particles[:, 1], s=4, color="green", alpha=0.6,
                   label="particles")
    for i, (x, y) in enumerate(landmarks):
        ax.add_patch(_circle((x, y), 0.08, color="red", fill=False, lw=1.5,
                             label="estimated landmarks" if i == 0 else None))
    st = explorer.state
    if st is not None and len(st.frontiers):
        ax.scatter(st.frontiers[:, 0], st.frontiers[:, 1], marker="x", color="red", s=20,
                   label="frontiers")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.grid(alpha=0.3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{summary['mode']}: {summary['steps']} steps, {summary['wall_time_s']:.1f} s, "
                 f"{summary['estimated_landmarks']} landmarks mapped, "
                 f"stop: {summary['stop_reason']}", fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)


def _circle(xy: tuple[float, float], r: float, **kw: Any) -> Any:
    from matplotlib.patches import Circle

    return Circle(xy, r, **kw)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run; returns the summary (also written to ``summary.json``)."""
    check_args(args)
    out = out_dir(args.out)
    with contextlib.ExitStack() as stack:
        rig = stack.enter_context(emulation(args)) if args.emulate else None
        env = gym.make("ACSLAMExploreReal-v0", **env_kwargs(args, rig))
        explorer = FrontierExplorer.for_env(env)
        with signals_as_interrupt():
            res = explore(env, explorer, args, rig)
        # the explorer and the filter live on after close(): read the final map from them
        slam = env.get_wrapper_attr("slam")
        landmarks = (np.asarray(slam.landmark_map()[0], dtype=np.float64).reshape(-1, 2)
                     if slam is not None else np.zeros((0, 2)))
        particles = np.asarray(slam.poses) if slam is not None else None
        if rig is not None:
            time.sleep(0.2)  # let the fake robot take in the last commands
        summary = summarise(res, args, explorer, rig, landmarks)
        summary["files"] = ["summary.json"]
        if res["obs"] is not None:  # nothing to draw when the devices never answered
            base = env.unwrapped
            plot_final(out / "final.png", res, summary, explorer, rig, landmarks, particles,
                       base.beam_angles, base.max_range)
            summary["files"].append("final.png")
    write_json(out / "summary.json", summary)
    return summary


def print_summary(s: dict[str, Any], out: str) -> None:
    """The console report."""
    where = f"map {s['map']!r} (emulated)" if s["mode"] == "emulate" else (
        f"robot {s['robot_port']}, laser {s['laser']}")
    print(f"\nExploration on {where}, filter {s['filter']}, FrontierExplorer")
    rows = [
        ("stop reason", "stop_reason"), ("error", "error"), ("steps", "steps"),
        ("wall time (s)", "wall_time_s"), ("step rate (Hz)", "step_rate_hz"),
        ("path length, odometry (m)", "path_length_m"), ("mean particles", "mean_particles"),
        ("landmarks mapped", "estimated_landmarks"), ("scans received", "scans_received"),
        ("scan rate (Hz)", "scan_rate_hz"), ("SIP rate (Hz)", "sip_rate_hz"),
        ("laser reconnects", "laser_reconnects"), ("stall onsets", "collisions"),
        ("battery (V)", "battery_v"), ("no frontier left", "exploration_done"),
    ]
    if s["mode"] == "emulate":
        rows += [("true landmarks", "true_landmarks"), ("coverage (truth)", "coverage"),
                 ("mean localisation error (m)", "mean_pose_error_m"),
                 ("final pose error (m)", "final_pose_error_m"),
                 ("map error (m)", "map_error_m"),
                 ("robot stopped at the end", "robot_stopped_after_motion")]
    for label, key in rows:
        if key == "error" and s.get(key) is None:
            continue
        print(f"  {label:<30} {fmt_value(s.get(key))}")
    print(f"  written to {Path(out).resolve()}: {', '.join(s['files'])}")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = _parsers.parse_args("real", argv)
    try:
        check_args(args)
    except ValueError as e:
        parser.error(str(e))
    logging.basicConfig(level=getattr(logging, args.log_level),
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    s = run(args)
    print_summary(s, args.out)
    return {"interrupted": 130, "error": 1}.get(s["stop_reason"], 0)


if __name__ == "__main__":
    raise SystemExit(main())
