"""Convex programs over planar contacts and wrenches (filled by the formulations issue)."""
