# sim — the default bench profile: the whole bench virtual and in-process.
#
# A physically plausible ARSSP for the bench, within the paper's envelope (section 2): platform
# (three frames) ≤ 3.5 kg, camera payload ≤ 6 kg, roll ±10°, pitch ±10°, azimuth ±30°.
# Every CAN device runs on the in-process rig's bus (python-can interface `arssp_rig`, which answers
# each SYNC inside its send: no receive threads) and every serial device on a pseudo-terminal, so
# `arssp-hil run pointing-accuracy` works on a fresh machine with no hardware and no root.
name: sim
description: Virtual ARSSP bench (in-process twins on the arssp_rig CAN bus and ptys)
backend: virtual            # virtual: twins in this process | external: devices found on the buses
sample_time_s: 0.001        # control period (1 kHz), SPEC §5

plant:
  # Principal moments of inertia of each frame about its own axes, kg·m².
  # Azimuth frame = camera (6 kg, about 0.30 × 0.20 × 0.20 m: m(a²+b²)/12 ≈ 0.04–0.065) plus its
  # ring; pitch frame ≈ 1.2 kg ring of 0.25 m; roll frame ≈ 1.8 kg yoke of 0.35 m.
  inertia_kg_m2:
    roll: [0.030, 0.040, 0.050]      # Jrx, Jry, Jrz
    pitch: [0.020, 0.015, 0.020]     # Jpx, Jpy, Jpz
    azimuth: [0.065, 0.055, 0.045]   # Jyx, Jyy, Jyz
  # Brushless torque motor + spur gear per axis (SPEC §2, eqs. 19–20).
  # k_t 0.12 N·m/A and k_e 0.12 V·s/rad (SI: k_t = k_e), R 2.0 Ω, gear 12:1. At the 24 V limit the
  # stall torque at the axis is n k_t u/R = 12·0.12·24/2 ≈ 17 N·m, far above the ≈0.6 N·m the paper's
  # roll reference (2° at 2 Hz on ≈0.11 kg·m²) and yaw reference (2° at 3 Hz on 0.045 kg·m²) need; the
  # back-EMF at the fastest reference rate (0.66 rad/s at the axis, 7.9 rad/s at the motor) is ≈ 1 V.
  motors:
    roll: {k_t: 0.12, k_e: 0.12, n: 12.0, R_ohm: 2.0, L_H: 0.0, b_m: 0.02}
    pitch: {k_t: 0.12, k_e: 0.12, n: 12.0, R_ohm: 2.0, L_H: 0.0, b_m: 0.02}
    azimuth: {k_t: 0.12, k_e: 0.12, n: 12.0, R_ohm: 2.0, L_H: 0.0, b_m: 0.02}
  # Stribeck friction at the axis (SPEC §2, eqs. 21–22). The paper gives no values: these are the
  # documented defaults for a preloaded bearing pair plus a spur mesh of this size.
  friction:
    roll: {F_c_Nm: 0.05, F_m_Nm: 0.08, v_s_rad_s: 0.01, k_v_Nms: 0.01, alpha_rad_s: 1.0e-4}
    pitch: {F_c_Nm: 0.04, F_m_Nm: 0.06, v_s_rad_s: 0.01, k_v_Nms: 0.01, alpha_rad_s: 1.0e-4}
    azimuth: {F_c_Nm: 0.03, F_m_Nm: 0.05, v_s_rad_s: 0.01, k_v_Nms: 0.01, alpha_rad_s: 1.0e-4}
  substeps: 4               # integrator substeps per control period
  other_axes: prescribed    # paper-sim: roll and azimuth follow their references as prescribed motion

# What the controllers, decoupler, friction compensation and CST conversion know (docs/control.md):
# `model:` with the same inertia_kg_m2 / motors / friction keys as plant:; absent here, so they use
# plant:'s values (perfect knowledge, said so in the record). `model_error: {inertia: 1.2, k_t: 0.8}`
# (keys inertia, k_t, k_e, R_ohm, b_m, n, friction; factors > 0) makes the model wrong on purpose.

axes:
  roll: {limits_deg: [-10.0, 10.0], voltage_limit_V: 24.0}
  pitch: {limits_deg: [-10.0, 10.0], voltage_limit_V: 24.0}
  azimuth: {limits_deg: [-30.0, 30.0], voltage_limit_V: 24.0}

controllers:
  default: smc-cmac
  pid: {kp: 400.0, ki: 2000.0, kd: 12.0, derivative_filter_hz: 150.0, integral_limit_V: 6.0}
  cmac-pid:
    kp: 400.0
    ki: 0.0
    kd: 12.0
    derivative_filter_hz: 150.0
    integral_limit_V: 6.0
    cmac: {levels: 500, generalization: 5, memory: 2048, input_range_deg: [-10.0, 10.0],
           eta: 0.1, momentum: 0.04, learning: plain, q: 1.34, beta: 0.0}
  smc:
    c: 30.0
    eta: 15.1
    delta0: 0.03
    delta1: 5.0
  smc-cmac:
    c: 30.0
    eta: 15.1
    delta0: 0.03
    delta1: 5.0
    cmac: {levels: 500, generalization: 5, memory: 2048, input_range_deg: [-10.0, 10.0],
           eta: 0.1, momentum: 0.04, learning: ca-os, q: 1.34, beta: 0.02}
  decoupler: {derivative_filter_hz: 50.0, back_emf: true}
  friction_compensation:
    enabled: true
    smooth_rate_rad_s: 0.002
    # At rest the compensation gives nothing and the SMC too little to free a joint a few
    # hundredths of an arcsecond off: once the reference has held, the joint has been still (|θ'|
    # below rest_rate_rad_s, two encoder counts a period) and the error outside ±error_arcsec on one
    # side for wait_s, a torque toward the reference ramps up by ramp_breakaways_per_s × the model's
    # breakaway torque per second, and drops to 0 once the joint moves (docs/control.md "Breakaway
    # compensation"). The wait leaves alone a joint that sticks for a moment under a moving base.
    # Part of friction compensation: off when `enabled` above is false.
    breakaway:
      enabled: true
      error_arcsec: 0.003
      ramp_breakaways_per_s: 5.0
      rest_rate_rad_s: 2.0e-5
      wait_s: 0.05

sensors:
  gyro_noise_rad_s: 2.0e-5       # white noise σ per 1 kHz sample (fibre-optic gyro class)
  # What GyroRate holds: `mean`, the mean rate over the SYNC period (an integrating board: its
  # angle increment since the last SYNC / the period, the fibre-optic gyro's native output), or
  # `sample`, the rate at the SYNC. The estimator integrates accordingly (docs/control.md).
  gyro_output: mean
  gyro_bias_rad_s: 0.0
  encoder_noise_rad: 0.0         # the encoder is exact to its resolution (DBC scale)
  # The turntable twin's hold jitter: at rest a real table's encoder reads ±1 count about its angle;
  # the twin's reported angle is off by −1, 0 or +1 × this, drawn per period from the seed. 0.15″ is
  # one count of a 23-bit encoder (1296000″ / 2^23); at most 15″ (the table's rotation accuracy).
  turntable_dither_arcsec: 0.15

devices:
  can:
    actuators: {interface: arssp_rig, channel: arssp-actuators, bitrate: 1000000}
    sensors: {interface: arssp_rig, channel: arssp-sensors, bitrate: 1000000}
  amplifiers:
    node_ids: {roll: 1, pitch: 2, azimuth: 3}
    heartbeat_ms: 100            # producer period written to 0x1017
    bench_heartbeat_ms: 100      # the bench's own heartbeat the amplifiers consume (0x1016)
    rpdo_timeout_ms: 20          # an amplifier that hears no RPDO for this long drops to a safe state
    current_limit_A: 12.0
    boot_timeout_s: 2.0
    # How the control law's voltage reaches the motors (drivers/README.md, "Modes"):
    #   voltage  the drive's manufacturer voltage mode (0x6060 = -1): the voltage as is (default)
    #   cst      cyclic synchronous torque (10), as off-the-shelf CiA 402 drives (EPOS4, Elmo, Copley,
    #            Technosoft) take it: the bench converts the voltage to motor torque by the nominal
    #            motor model at the measured encoder rate, in ‰ of the drive's rated torque 0x6076
    # Axes a protocol moves as prescribed motion (paper-sim's roll and azimuth) run cyclic synchronous
    # position (8) whatever this says.
    mode: voltage
    # Which objects the bench writes and maps (drivers/README.md, "Object maps"): cia402 (default:
    # standard CiA 301/402 objects only) or arssp-twin (this project's drive, the twins: the voltage
    # mode and its manufacturer objects 0x2000-0x2010). Per drive: per_axis: {roll: {object_map: …}}.
    object_map: arssp-twin
  sensor_boards:
    board_ids: {roll: 1, pitch: 2, azimuth: 3}
    frame_deadline_ms: 0.9       # all of a cycle's frames must be in within this after SYNC
  # still_tolerance_arcsec: the most a reported angle may change between two instrument polls (50 ms)
  # for the base to count as still (with no axis reporting moving): above the hold jitter, below the
  # 1.8″ the slowest rate (0.01°/s) covers in a poll (docs/control.md, "Pointing drift")
  # remote_arming: the bench closes the twin's interlock itself (no operator at a twin); a real rig's
  # interlock is armed by the operator at the turntable controller (lab: false)
  turntable: {port: virtual, baudrate: 115200, timeout_s: 0.5, retries: 2, still_tolerance_arcsec: 1.0,
              remote_arming: true}
  autocollimator: {port: virtual, baudrate: 115200, timeout_s: 1.0, line_format: elcomat}

protocols:
  paper-sim:
    duration_s: 2.0
    coupling_window_s: [0.45, 2.0]
    settling_band_pct: 2.0
    claims:                      # the paper's claims, measured apart (docs/paper-sim.md)
      # plant friction torques × these; 0 friction off, 1 this profile's own. 0.1: pitch's breakaway
      # (0.006 N·m) between the RMS (0.0046) and the peak (0.016 N·m) torque roll and yaw put on it.
      # Per scale 6 extra runs of duration_s (each variant moving and still; 3 fewer at scale 1).
      friction_scales: [0.0, 0.1, 1.0]
      binding_friction_scales: [0.0]   # a claim failing here fails the run (0 always does)
    limits:
      decoupling_coupling_reduction_pct: [50.0, 100.0]   # decoupling cuts it at least by half
      smc_cmac_coupling_margin_pct: [0.0, 100.0]         # SMC-CMAC's is the least
      # SMC-CMAC's overshoot is the least; differences within 0.01 % of the 1° step (0.36″, the
      # gyro-noise level: friction off, all three overshoot < 0.001 %) are ties
      smc_cmac_overshoot_margin_pct: [-0.01, 100.0]
  pointing-accuracy:
    axes: [pitch, roll]
    beta_deg: [-5.0, -4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    move_rate_deg_s: 20.0        # turntable slew between steps
    settle_s: 0.6                # wait after the turntable reports in position
    window_s: 0.4                # autocollimator averaging window (10 samples at 25 Hz)
    limits:
      pitch_pointing_rms_arcsec: [0.0, 20.0]
      pitch_pointing_peak_arcsec: [0.0, 40.0]
      roll_pointing_rms_arcsec: [0.0, 20.0]
      roll_pointing_peak_arcsec: [0.0, 40.0]
      pitch_pointing_dynamic_rms_arcsec: [0.0, 30.0]
      pitch_pointing_dynamic_peak_arcsec: [0.0, 90.0]
      roll_pointing_dynamic_rms_arcsec: [0.0, 30.0]
      roll_pointing_dynamic_peak_arcsec: [0.0, 90.0]
  tracking:
    axes: [pitch, roll]
    amplitude_deg: 1.0
    segment_s: 2.0               # each of step, ramp, sine (≥ 1 s: the step's hold window needs it)
    sine_hz: 1.0
    turntable_excitation: {amplitude_deg: 2.0, frequency_hz: 0.5}
    settling_band_pct: 2.0
    limits:
      pitch_tracking_rms_deg: [0.0, 0.05]
      pitch_tracking_peak_deg: [0.0, 0.3]
      pitch_overshoot_pct: [0.0, 10.0]
      pitch_settling_time_s: [0.0, 0.5]
      pitch_steady_state_error_deg: [0.0, 0.01]
      pitch_coupling_rms_deg: [0.0, 0.001]
      roll_tracking_rms_deg: [0.0, 0.05]
      roll_tracking_peak_deg: [0.0, 0.3]
      roll_overshoot_pct: [0.0, 10.0]
      roll_settling_time_s: [0.0, 0.5]
      roll_steady_state_error_deg: [0.0, 0.01]
      roll_coupling_rms_deg: [0.0, 0.001]
  identify:                      # system identification (docs/identify.md); writes RUN_DIR/model.yaml
    axes: [roll, pitch, azimuth] # excited one at a time, the others held at 0, the turntable still
    amplitude_fraction: 0.4      # multisine peak angle, of the nearer angle limit
    voltage_fraction: 0.45       # command clip, of the voltage limit (below the supervisor's 0.5 stuck check)
    multisine_s: 2.5             # fitted (inertia, viscous, electrical)
    validation_s: 1.0            # another multisine, never fitted: the report's validation segment
    multisine_hz: [0.4, 8.0]
    pass_rates_deg_s: [6.0, 24.0]  # constant-rate passes, both directions (friction)
    pass_amplitude_deg: 5.0      # passes between ±this (at most amplitude_fraction of the limit)
    coupled_s: 3.0               # then all axes at once (regression of every moment; 0: none)
    bandwidth_hz: 10.0           # the excitation loop's PD
    abort_error_deg: 2.0         # tracking error beyond which an axis is abandoned (0 V)
    torque_constant: k_e         # k_e: n·k_t = identified n·k_e (k_t = k_e in SI, BLDC) | prior: the model's n·k_t
    limits:
      roll_torque_validation_rms_pct: [0.0, 20.0]
      pitch_torque_validation_rms_pct: [0.0, 20.0]
      azimuth_torque_validation_rms_pct: [0.0, 20.0]
      roll_voltage_validation_rms_pct: [0.0, 5.0]
      pitch_voltage_validation_rms_pct: [0.0, 5.0]
      azimuth_voltage_validation_rms_pct: [0.0, 5.0]
  isolation:                     # base sines over frequency, boresight residual vs base motion (dB)
    axes: [pitch, roll]          # the turntable axis driven, one after the other
    frequencies_hz: [0.1, 0.2, 0.5, 1.0, 2.0, 4.0]  # ≤ what the table's 90°/s and 150°/s² allow
    amplitude_deg: 0.2           # 150°/s² reaches 4.36 Hz at 0.2°, 1.95 Hz at 1°
    cycles_per_point: 2          # periods fitted per frequency (least squares at the known frequency)
    settle_cycles: 1             # periods run first and not fitted (the sine's start, the transient)
    limits:                      # per frequency band, low ≤ f < high; below -140 dB is no reading (docs/protocols.md)
      - band_hz: [0.0, 0.5]
        limits: {pitch_attenuation_db: [55.0, 140.0], roll_attenuation_db: [55.0, 140.0]}
      - band_hz: [0.5, 2.0]
        limits: {pitch_attenuation_db: [42.0, 140.0], roll_attenuation_db: [42.0, 140.0]}
      - band_hz: [2.0, 5.0]
        limits: {pitch_attenuation_db: [30.0, 140.0], roll_attenuation_db: [30.0, 140.0]}

imaging:                       # the aerial camera, for `arssp-hil sharpness --from-run`
  focal_length_m: 0.1
  pixel_pitch_m: 5.5e-6
  exposure_s: 0.02

faults: []
