"""RECORDING STAND-IN for ``crazyflie_py.uav_trajectory`` (see the package docstring).

``loadcsv`` reads the file as upstream's documented behaviour does (Crazyswarm2
``crazyflie_py/crazyflie_py/uav_trajectory.py`` at f6154e2, ``Trajectory.loadcsv``:
``np.loadtxt(..., delimiter=',', skiprows=1, usecols=range(33))`` without ``ndmin=2``, then
indexing rows), so a file with one piece fails with IndexError as it does there.
"""

from types import SimpleNamespace

import numpy as np


class Trajectory:
    def __init__(self):
        self.rows = None
        self.duration = None

    def n_pieces(self):
        return len(self.rows)

    def loadcsv(self, filename):
        data = np.loadtxt(filename, delimiter=",", skiprows=1, usecols=range(33))
        self.rows = [row for row in data]
        self.duration = float(np.sum(data[:, 0]))

    def eval(self, t):  # noqa: A003 (upstream's name)
        start = 0.0
        for row in self.rows:
            if t <= start + row[0] or row is self.rows[-1]:
                local = t - start
                powers = local ** np.arange(8)
                return SimpleNamespace(pos=np.array([row[1 + 8 * a:9 + 8 * a] @ powers for a in range(3)]))
            start += row[0]
        raise ValueError(t)
