"""spacegen: symbolic code generation for chains of rigid bodies, 4x4 matrix method."""

__version__ = "0.1.0"
