"""MuJoCo backend: robot models, damage, reality gap, the HAL on MuJoCo, batched episodes."""
