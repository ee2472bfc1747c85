"""The gate-racing environment: batched core, SB3 VecEnv and gymnasium env over it."""

from hexsitl.env.config import CrashReason, EnvConfig, StartConfig

__all__ = ["EnvConfig", "StartConfig", "CrashReason"]


def register():
    """Register `hexsitl/GateRace-v0` with gymnasium (idempotent)."""
    import gymnasium

    if "hexsitl/GateRace-v0" not in gymnasium.registry:
        gymnasium.register(id="hexsitl/GateRace-v0", entry_point="hexsitl.env.gym_env:GateRaceEnv")
