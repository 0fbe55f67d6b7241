"""sphale: SPH-ALE solver for fast free-surface flows (Pelton jets and friends)."""
__version__ = "0.1.0"
