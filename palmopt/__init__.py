"""palmopt: sensorless, nonprehensile parts orienting with two palms.

>>> import palmopt
>>> device = palmopt.Device()
>>> [s.label for s in palmopt.stable_states(palmopt.default_part(), device, device.configuration(30, 50))][:3]
['L:4-0', 'L:3-4', 'R:4-0']
"""

from .continuation import Continuation, Event, follow
from .device import Configuration, Device
from .errors import DeviceError, MechanicsError, PalmoptError, PartError
from .part import Part
from .part_io import load_part, part_from_dict, part_to_dict, save_part
from .parts import default_part
from .potential import PotentialCurve, potential, wedged_position
from .states import Contact, State, stable_states

__version__ = "0.1.0"

__all__ = [
    "Configuration", "Contact", "Continuation", "Device", "DeviceError", "Event", "MechanicsError",
    "PalmoptError", "Part", "PartError", "PotentialCurve", "State", "default_part", "follow",
    "load_part", "part_from_dict", "part_to_dict", "potential", "save_part", "stable_states",
    "wedged_position",
]
