"""The one exception hierarchy of palmopt.

Every error a user can cause derives from :class:`PalmoptError`; its message names the problem and
the offending value in one line, so that the CLI can print it as it is.

>>> issubclass(PartError, PalmoptError) and issubclass(DeviceError, PalmoptError)
True
"""

from __future__ import annotations


class PalmoptError(Exception):
    """Base class of every error palmopt raises on purpose."""


class PartError(PalmoptError, ValueError):
    """A part description (vertices, centre of mass, mass, mu_max, file) is not acceptable."""


class DeviceError(PalmoptError, ValueError):
    """A device description or a palm configuration is not acceptable."""


class MechanicsError(PalmoptError):
    """A mechanics question has no answer for the given inputs (e.g. no wedged pose)."""


class SimulationError(PalmoptError):
    """The physics simulation (palmopt.sim) cannot run a plan or placement as given."""


class PlanningError(PalmoptError, ValueError):
    """A planning request is not acceptable (unknown goal or start label, bad mu_max or calibration)."""


class NoPlanError(PalmoptError):
    """No robust plan exists for the request; the message says why (the CLI exits with code 3)."""
