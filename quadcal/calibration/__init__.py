"""Calibration of the centroidal parameters (thesis chapter 4): CoM bisection and height, inertia by
sinusoidal excitation, the two-leg balance check, and calibrated profiles. Robot-free maths lives here; the
procedures that drive the robot are quadcal.experiments.calibrate_com and quadcal.experiments.excite_inertia."""
