#!/usr/bin/env python3
"""Fly a swarmgpt show with Crazyswarm2, from the ground and back to it (written by swarmgpt).

Start the Crazyswarm2 server first (``ros2 launch crazyflie launch.py backend:=cpp
crazyflies_yaml_file:=$PWD/crazyflies.yaml``), put every drone on its ``initial_position``, then
run ``python3 fly_show.py``. README.md beside this file has the checklist.

Every drone's certified trajectory starts on the ground, climbs, flies the choreography, lands
and ends on the ground: the script only uploads it and starts it, for all drones at once with
the broadcast ``startTrajectory`` (one per part), in absolute coordinates (``relative=False``).
Show time is song time: the song starts at show time 0, ``song_start_s`` after the take-off
begins; the script prints SONG at that moment (or start the song when it says so).

Ctrl-C aborts to a landing: every drone descends vertically from where its trajectory had it,
all with one duration, so that a drone above another (closer than the horizontal envelope) stops
one vertical envelope above it and hovers there for you to land by hand; the others land.
"""

import json
import signal
import sys
from pathlib import Path

from crazyflie_py import Crazyswarm
from crazyflie_py.uav_trajectory import Trajectory

HERE = Path(__file__).resolve().parent
SHOW = json.loads((HERE / "show.json").read_text())
ABORT_DESCENT_SPEED = 0.3  # m/s, average speed of the abort descent
TOUCHDOWN_S = 1.0  # s, the final land command (to the ground spots' height) that stops the motors


def load(name):
    trajectory = Trajectory()
    trajectory.loadcsv(str(HERE / name))
    return trajectory


def upload(robots, trajectories, part):
    """Upload ``part`` of every drone into its half of the trajectory memory."""
    slot = part % 2
    for name, cf in robots.items():
        cf.uploadTrajectory(slot + 1, slot * SHOW["part_pieces"], trajectories[name][part])


def planned(trajectories, part, local_s):
    """Where each drone's trajectory has it ``local_s`` seconds into ``part``: {name: [x, y, z]}."""
    out = {}
    for name, parts in trajectories.items():
        piece = parts[part]
        out[name] = [float(v) for v in piece.eval(min(max(local_s, 0.0), piece.duration)).pos]
    return out


def abort_plan(positions, ground_z, envelope_m):
    """Target heights of a vertical abort descent: {name: (z, lands)}.

    ``envelope_m`` = [x, y, z] separation of two drones (the certificate's 2 × radii). Drones
    are taken lowest first; one that overlaps a lower one horizontally stops ``envelope_m[2]``
    above that one's target and hovers, the others land on ``ground_z``. All descend with one
    duration, so every vertical gap changes linearly from what it was to what it will be and
    never drops below the smaller of the two.
    """
    ex, ey, ez = envelope_m
    order = sorted(positions, key=lambda name: positions[name][2])
    targets = {}
    for i, name in enumerate(order):
        x, y, _ = positions[name]
        below = [targets[other][0] for other in order[:i]
                 if ((positions[other][0] - x) / ex) ** 2 + ((positions[other][1] - y) / ey) ** 2 < 1.0]
        z = max(below) + ez if below else ground_z
        targets[name] = (min(z, positions[name][2]), not below)
    return targets


def land_now(robots, clock, trajectories, elapsed_s):
    """Abort ``elapsed_s`` seconds after the trajectories started: see :func:`abort_plan`."""
    part = max(k for k, (start_s, _) in enumerate(SHOW["parts"]) if start_s <= max(elapsed_s, 0.0))
    positions = planned(trajectories, part, elapsed_s - SHOW["parts"][part][0])
    targets = abort_plan(positions, SHOW["ground_z"], SHOW["envelope_m"])
    drop = max(positions[name][2] - targets[name][0] for name in positions)
    duration = max(1.0, drop / ABORT_DESCENT_SPEED)
    print(f"ABORT: descending for {duration:.1f} s", flush=True)
    for name, cf in robots.items():
        x, y, _ = positions[name]
        cf.goTo([x, y, targets[name][0]], 0.0, duration)
    clock.sleep(duration + 0.5)
    for name, cf in robots.items():
        if targets[name][1]:
            cf.land(targetHeight=SHOW["ground_z"], duration=TOUCHDOWN_S)
        else:
            print(f"ABORT: {name} hovers at z = {targets[name][0]:.2f} m above a landed drone: "
                  "move it sideways and land it by hand", flush=True)
    clock.sleep(TOUCHDOWN_S + 0.5)


def main():
    swarm = Crazyswarm()
    clock, allcfs = swarm.timeHelper, swarm.allcfs
    # Own Ctrl-C: the default handler shuts ROS down, and then no landing command could be sent.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    robots = {name: allcfs.crazyfliesByName[name] for name in SHOW["robots"]
              if name in allcfs.crazyfliesByName}
    missing = sorted(set(SHOW["robots"]) - set(robots))
    if missing:
        sys.exit(f"fly_show: {', '.join(missing)} not enabled in the server's crazyflies.yaml")
    parts = SHOW["parts"]
    if len(parts) > 1:
        print(f"fly_show: {len(parts)} parts, uploaded in flight: use the C++ server "
              "(backend:=cpp); the cflib backend writes every upload at byte 0 and would "
              "overwrite the part in flight", flush=True)
    trajectories = {name: [load(f) for f in files] for name, files in SHOW["robots"].items()}
    upload(robots, trajectories, 0)
    song = SHOW["song_start_s"]
    print(f"fly_show: take-off in 3 s; the song starts {song:.2f} s after take-off begins "
          f"(show time 0); the show lasts {SHOW['duration_s']:.1f} s", flush=True)
    clock.sleep(3.0)
    begin = clock.time()
    song_cued = song <= 0

    def wait_until(show_s):
        nonlocal song_cued
        while clock.time() - begin < show_s:
            if not song_cued and clock.time() - begin >= song:
                print("SONG", flush=True)
                song_cued = True
            clock.sleep(min(0.02, show_s - (clock.time() - begin)))

    try:
        for part, (start_s, _) in enumerate(parts):
            wait_until(start_s)
            late = clock.time() - begin - start_s
            if late > 0.05:  # the uploads took longer than the part before: all wait together
                print(f"LATE: part {part + 1} starts {late:.2f} s late (its upload took longer than "
                      "the part before it); the swarm hovered at that part's end, together, and "
                      "is now behind the song", flush=True)
            allcfs.startTrajectory(part % 2 + 1, timescale=1.0, reverse=False, relative=False)
            if part + 1 < len(parts):  # fill the other half of the memory while this part flies
                upload(robots, trajectories, part + 1)
        wait_until(SHOW["duration_s"])
        allcfs.land(targetHeight=SHOW["ground_z"], duration=TOUCHDOWN_S)
        clock.sleep(TOUCHDOWN_S + 0.5)
    except KeyboardInterrupt:
        land_now(robots, clock, trajectories, clock.time() - begin)


if __name__ == "__main__":
    main()
