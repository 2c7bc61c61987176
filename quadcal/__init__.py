"""quadcal: calibration and experiments for quadruped robots (Unitree A1 with an optional reaction-wheel module).

Heavy libraries (mujoco, pinocchio, osqp) are imported lazily by the modules that need them,
so `import quadcal` and `quadcal --help` stay fast.
"""

__version__ = "0.1.0"
