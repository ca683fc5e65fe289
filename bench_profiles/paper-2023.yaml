# paper-2023 — the plant parameters of Ran, Shi, Lin, Meng (Machines 2023, 11(1), 5), section 4.1,
# verbatim. Everything not given by the paper (devices, limits, sensors, protocol settings) is taken
# from the `sim` profile.
#
# The paper gives no units. We read them as SI (N·m/A, V·s/rad, Ω, kg·m²) and say so in reports.
#
# CAVEAT (SPEC §2): n_y = 0.025 leaves the azimuth axis with n k_t / R ≈ 0.019 torque units per volt
# at stall, so the paper's yaw reference (2° at 3 Hz, ≈ 12 rad/s² on Jyz = 1.025, i.e. ≈ 13 torque
# units) cannot be driven with it: it would need ≈ 650 V. The paper's analysis object is the pitch
# axis; with `other_axes: prescribed` (the default) roll and azimuth follow their references as
# prescribed motion and only their coupling into pitch is studied.
name: paper-2023
extends: sim
description: The paper's simulation parameters (section 4.1), devices virtual as in sim

plant:
  inertia_kg_m2:
    roll: [1.56, 1.56, 2.38]       # Jrx, Jry, Jrz
    pitch: [0.24, 0.24, 1.56]      # Jpx, Jpy, Jpz
    azimuth: [0.65, 0.413, 1.025]  # Jyx, Jyy, Jyz
  motors:                          # k_t = 6, k_e = 1.2, R = 7.77, b_m = 1.5; n_r 6.5, n_p 7, n_y 0.025
    roll: {k_t: 6.0, k_e: 1.2, n: 6.5, R_ohm: 7.77, L_H: 0.0, b_m: 1.5}
    pitch: {k_t: 6.0, k_e: 1.2, n: 7.0, R_ohm: 7.77, L_H: 0.0, b_m: 1.5}
    azimuth: {k_t: 6.0, k_e: 1.2, n: 0.025, R_ohm: 7.77, L_H: 0.0, b_m: 1.5}
  # The paper gives no friction values; these defaults are scaled to the paper's inertias (≈ 2% of
  # the pitch axis's stall torque per volt · 24 V).
  friction:
    roll: {F_c_Nm: 0.4, F_m_Nm: 0.6, v_s_rad_s: 0.01, k_v_Nms: 0.05, alpha_rad_s: 1.0e-4}
    pitch: {F_c_Nm: 0.3, F_m_Nm: 0.45, v_s_rad_s: 0.01, k_v_Nms: 0.05, alpha_rad_s: 1.0e-4}
    azimuth: {F_c_Nm: 0.01, F_m_Nm: 0.015, v_s_rad_s: 0.01, k_v_Nms: 0.001, alpha_rad_s: 1.0e-4}
  other_axes: prescribed

axes:
  roll: {limits_deg: [-10.0, 10.0], voltage_limit_V: 30.0}
  pitch: {limits_deg: [-10.0, 10.0], voltage_limit_V: 30.0}
  azimuth: {limits_deg: [-30.0, 30.0], voltage_limit_V: 30.0}

protocols:
  paper-sim:
    claims:
      # 0.3: pitch's breakaway (0.135 N·m) between the RMS (0.10) and the peak (0.37 N·m) torque roll
      # and yaw put on it in the coupling window
      friction_scales: [0.0, 0.3, 1.0]
  identify:
    # the azimuth's gear n = 0.025 (see the caveat above) leaves it 0.019 N·m per volt: it cannot
    # follow the friction passes within the excitation's 45 % of 30 V (measured: abandoned, saturated)
    axes: [roll, pitch]
    torque_constant: prior     # the printed k_t = 6 ≠ k_e = 1.2: J's scale from the model's n·k_t
