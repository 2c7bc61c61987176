"""The realistic robot between MuJoCo and the controller: sensor, actuator, timing and contact models.

Pure numerics on arrays (no MuJoCo): `config` holds the profile's parameters, `draws` what one run draws from its
seed, and one module per model. The MuJoCo backend (and through it the emulator) applies them.
"""
