"""RECORDING STAND-IN for Crazyswarm2's ``crazyflie_py`` (ROS 2 cannot be installed here).

It mimics the API an exported ``fly_show.py`` uses (``Crazyswarm().allcfs`` with
``crazyfliesByName``, per-drone and broadcast commands, ``timeHelper``), flies nothing, and
appends one JSON line per command to the file named by ``RECORDING_STANDIN_LOG``::

    {"command": "startTrajectory", "robots": ["cf0", ...], "args": {...}, "t": 3.0, "wall": ...}

``t`` is the stand-in's virtual clock (``timeHelper.sleep`` advances it at once), ``wall`` the
real ``time.perf_counter()`` when the command was sent. ``RECORDING_STANDIN_UPLOAD_S`` (virtual
seconds, default 0) is what each ``uploadTrajectory`` takes, as a radio upload would. ``RECORDING_STANDIN_INTERRUPT_AT`` (virtual
seconds) makes a sleep raise KeyboardInterrupt when it crosses that time, like a Ctrl-C.
The robots are read from ``RECORDING_STANDIN_ROBOTS`` (comma-separated names).
"""

import json
import os
import time


class _Recorder:
    def __init__(self):
        self.now = 0.0
        self.log = os.environ.get("RECORDING_STANDIN_LOG")
        interrupt = os.environ.get("RECORDING_STANDIN_INTERRUPT_AT")
        self.interrupt_at = float(interrupt) if interrupt else None
        self.upload_s = float(os.environ.get("RECORDING_STANDIN_UPLOAD_S", "0"))

    def record(self, command, robots, **args):
        if self.log:
            with open(self.log, "a") as handle:
                handle.write(json.dumps({"command": command, "robots": robots, "args": args,
                                         "t": self.now, "wall": time.perf_counter()}) + "\n")


class RecordingStandInTimeHelper:
    def __init__(self, recorder):
        self._recorder = recorder

    def time(self):
        return self._recorder.now

    def sleep(self, duration):
        recorder = self._recorder
        target = recorder.now + max(0.0, duration)
        if recorder.interrupt_at is not None and recorder.now < recorder.interrupt_at <= target:
            recorder.now = recorder.interrupt_at
            recorder.interrupt_at = None
            raise KeyboardInterrupt
        recorder.now = target

    def isShutdown(self):  # noqa: N802 (upstream's name)
        return False


class _RecordingStandInCommands:
    """The high-level commands, per drone or broadcast depending on ``_send``."""

    def startTrajectory(self, trajectoryId, timescale=1.0, reverse=False, relative=True,  # noqa: N802, N803
                        groupMask=0):  # noqa: N803
        self._send("startTrajectory", trajectoryId=trajectoryId, timescale=timescale,
                   reverse=reverse, relative=relative)

    def takeoff(self, targetHeight, duration, groupMask=0):  # noqa: N803
        self._send("takeoff", targetHeight=targetHeight, duration=duration)

    def land(self, targetHeight, duration, groupMask=0):  # noqa: N803
        self._send("land", targetHeight=targetHeight, duration=duration)


class RecordingStandInCrazyflie(_RecordingStandInCommands):
    def __init__(self, recorder, name):
        self._recorder, self.name = recorder, name

    def _send(self, command, **args):
        self._recorder.record(command, [self.name], **args)

    def uploadTrajectory(self, trajectoryId, pieceOffset, trajectory):  # noqa: N802, N803
        self._send("uploadTrajectory", trajectoryId=trajectoryId, pieceOffset=pieceOffset,
                   pieces=trajectory.n_pieces(), duration=trajectory.duration)
        self._recorder.now += self._recorder.upload_s  # upstream's upload blocks until done

    def goTo(self, goal, yaw, duration, relative=False, groupMask=0):  # noqa: N802, N803
        self._send("goTo", goal=[float(v) for v in goal], yaw=yaw, duration=duration,
                   relative=relative)


class RecordingStandInServer(_RecordingStandInCommands):
    """``allcfs``: a broadcast command addresses every robot with one record."""

    def __init__(self, recorder):
        self._recorder = recorder
        names = [n for n in os.environ.get("RECORDING_STANDIN_ROBOTS", "").split(",") if n]
        self.crazyflies = [RecordingStandInCrazyflie(recorder, n) for n in names]
        self.crazyfliesByName = {cf.name: cf for cf in self.crazyflies}  # noqa: N815

    def _send(self, command, **args):
        self._recorder.record(command, sorted(self.crazyfliesByName), **args)


class RecordingStandInCrazyswarm:
    def __init__(self):
        recorder = _Recorder()
        self.allcfs = RecordingStandInServer(recorder)
        self.timeHelper = RecordingStandInTimeHelper(recorder)  # noqa: N815


Crazyswarm = RecordingStandInCrazyswarm
