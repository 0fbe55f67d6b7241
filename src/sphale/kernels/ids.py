"""Kernel ids: the TOML string maps to an int used inside compiled loops."""
from enum import IntEnum


class KernelId(IntEnum):
    WENDLAND_C2 = 0
    CUBIC_SPLINE = 1


KERNEL_NAMES = {"wendland_c2": KernelId.WENDLAND_C2, "cubic_spline": KernelId.CUBIC_SPLINE}

#: support radius in units of h, R = KAPPA h (both kernels have compact support 2h)
KAPPA = 2.0
