"""Linear contact-implicit MPC (CI-MPC) on a centroidal quadruped (thesis chapter 3).

Modules, each with one job:
    model           centroidal model of eq. 3.31 (body + four point-mass feet, foot forces as inputs)
    surfaces        signed-distance contact surfaces (ground, smooth box step, wall) and environments
    residual        time-stepping contact residual of eq. 3.9–3.18 and its Jacobians
    interior_point  Mehrotra primal-dual interior point for complementarity residuals
    dynamics        contact step / IFT sensitivities (eq. 3.25–3.27) / closed-loop simulator
    linearized      linearized contact-implicit dynamics (eq. 3.28–3.29), batched structured solver
    reference       reference storage (npz + JSON), feasibility check, offline linearization
    gaits           hand-designed seed motions (stand, trot, box-climb, wall-lean)
    refgen          offline reference trajectory optimization (thesis §3.6.1)
    policy          Gauss-Newton CI-MPC policy (eq. 3.30) with time budget and fallback
    state           robot state → centroidal (q_prev, q_now)
    force_tracking  eq. 3.32: the plan's feet and foot forces → joint torques of the full robot
"""
