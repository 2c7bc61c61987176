# CoM calibration Monte Carlo: 20 random ground-truth payloads (0 to 2 kg within ±5 cm of the trunk centre)
# that only MuJoCo knows; the bisection must find the CoM they shift.
#   quadcal sweep commands/calibrate_com_montecarlo.yaml --workers 2
#   python benchmarks/calibrate_com_montecarlo.py      (the same 20 draws, statistics as JSON)
# sim_payload is drawn per component, in the option's order KG X Y Z:
#   mass_kg [0, 2], x [-0.05, 0.05], y [-0.05, 0.05], z [-0.05, 0.05] (m, base frame).
command: calibrate-com
description: 20 random payloads, planar and height CoM error against the MuJoCo ground truth
profile: a1_rw
backend: mujoco
params:
  tolerance_mm: 1.0
  t_thres: 0.4
  tilt_deg: 10.0
sweep:
  seeds: 20
  random:
    sim_payload: [[0, 2], [-0.05, 0.05], [-0.05, 0.05], [-0.05, 0.05]]
  metrics:
    - com_error_mm.planar
    - com_error_mm.z
    - com_uncertainty_mm.planar
    - probes
    - wall_time_s
