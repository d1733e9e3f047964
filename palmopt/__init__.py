"""palmopt: sensorless, nonprehensile parts orienting with two palms."""

__version__ = "0.1.0"
