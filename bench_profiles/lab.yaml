# lab — template for the real rig. Copy it, fill in the ports and the plant of YOUR platform, and run
# `arssp-hil profiles validate my-lab.yaml` before the first run.
#
# Wiring: two CAN buses at 1 Mbit/s, each with 120 Ω termination at both ends.
#   actuators: the three amplifiers (CANopen CiA 301/402, standard objects: arssp_hil/drivers/README.md)
#   sensors:   the three gyro/encoder boards (frames in arssp_hil/drivers/sensor_boards.dbc)
# Serial: the two-axis motion-simulation turntable and the NORMAT5000 autocollimator (protocols in
# arssp_hil/drivers/SERIAL.md).
name: lab
extends: sim
description: Template for the real rig — edit interfaces, channels, node IDs, ports before use
backend: external
# results_db: postgresql://bench@results.lab/arssp   # the lab's results database (docs/results.md);
#                                                     # default: index.sqlite beside the run directories

plant:                      # on the rig there is no simulated plant: only its solver settings apply
  other_axes: controlled    # on the rig every axis is driven by its own amplifier

# What the controllers, the decoupler, friction compensation and the CST torque conversion know of
# YOUR platform (required with backend: external). Replace these placeholder values (sim's) with the
# identified ones: inertias from CAD or a swing test, motor constants from the data sheet or a
# locked-rotor test, friction from a slow constant-speed sweep.
model:
  inertia_kg_m2:
    roll: [0.030, 0.040, 0.050]      # Jrx, Jry, Jrz
    pitch: [0.020, 0.015, 0.020]     # Jpx, Jpy, Jpz
    azimuth: [0.065, 0.055, 0.045]   # Jyx, Jyy, Jyz
  motors:
    roll: {k_t: 0.12, k_e: 0.12, n: 12.0, R_ohm: 2.0, L_H: 0.0, b_m: 0.02}
    pitch: {k_t: 0.12, k_e: 0.12, n: 12.0, R_ohm: 2.0, L_H: 0.0, b_m: 0.02}
    azimuth: {k_t: 0.12, k_e: 0.12, n: 12.0, R_ohm: 2.0, L_H: 0.0, b_m: 0.02}
  friction:
    roll: {F_c_Nm: 0.05, F_m_Nm: 0.08, v_s_rad_s: 0.01, k_v_Nms: 0.01, alpha_rad_s: 1.0e-4}
    pitch: {F_c_Nm: 0.04, F_m_Nm: 0.06, v_s_rad_s: 0.01, k_v_Nms: 0.01, alpha_rad_s: 1.0e-4}
    azimuth: {F_c_Nm: 0.03, F_m_Nm: 0.05, v_s_rad_s: 0.01, k_v_Nms: 0.01, alpha_rad_s: 1.0e-4}

# The breakaway ramp (docs/control.md "Breakaway compensation") is tuned to sim's sensors: a band of
# 0.003″ is 1.5 counts of sim's 1e-8 rad encoders. With a real encoder's count (a 23-bit one is
# 0.15″) an error of one count is always outside that band and the ramp would kick the joint from
# count to count; and with a model's friction far above the rig's it kicks a free joint. Off here:
# to use it, set error_arcsec above your encoder's count and the estimate's noise at rest,
# rest_rate_rad_s to two counts a period, and the model's friction from the sweep.
controllers:
  friction_compensation:
    breakaway: {enabled: false}

devices:
  # Any other python-can bus keyword of the interface goes in `bus_kwargs: {...}` (drivers/README.md).
  can:
    actuators: {interface: socketcan, channel: can0, bitrate: 1000000}
    sensors: {interface: socketcan, channel: can1, bitrate: 1000000}
  clock: wall                                   # drives keep their own time: realtime pacing, wall-clock heartbeat
  amplifiers:
    node_ids: {roll: 1, pitch: 2, azimuth: 3}   # as set by the amplifiers' DIP switches / LSS
    heartbeat_ms: 100
    bench_heartbeat_ms: 100
    rpdo_timeout_ms: 20
    current_limit_A: 8.0                        # below the motor's continuous rating
    boot_timeout_s: 5.0
    # Standard CiA 402 drives (drivers/README.md, "Object maps"): cyclic synchronous torque, the limits
    # written to 0x6072 (‰ of the drive's rated torque 0x6076) and 0x6073 (current_limit_A in ‰ of
    # 0x6075), the timeouts below suiting drives that release a brake or commutate on enabling.
    object_map: cia402
    mode: cst
    max_torque_permille: 1000                   # lower it for the first motion (docs: bring-up)
    sdo_timeout_s: 0.5
    enable_timeout_s: 2.0                       # each CiA 402 transition, confirmed by 0x6041
    mode_timeout_s: 1.0                         # 0x6061 polled until it shows 0x6060
    abort_connection_option: 3                  # 0x6007: quick stop on a lost bench heartbeat / RPDO
    quick_stop_option: 2                        # 0x605A: quick stop ramp, then SWITCH ON DISABLED
    # position_counts_per_rev: 1048576          # CSP unit, counts per axis revolution; default: read
    #                                           # 0x608F (× the gear ratio 0x6091) from the drive
  sensor_boards:
    board_ids: {roll: 1, pitch: 2, azimuth: 3}
    frame_deadline_ms: 0.9
  # The base counts as still (the estimator's gyro-bias correction) while no axis reports moving and
  # each reported angle changes by at most this between two 50 ms polls. Watch POS? of YOUR table at
  # rest: set it above twice its hold jitter, below 1.8″ (docs/control.md, "Pointing drift").
  # The operator arms the interlock at the turntable controller (door closed) before a run; the bench
  # only reads it and refuses to move while it is open. commands: FILE (default the built-in table),
  # echo, command_terminator / reply_terminator (CR, LF, CRLF): drivers/SERIAL.md.
  turntable: {port: /dev/ttyUSB0, baudrate: 115200, timeout_s: 0.5, retries: 2, still_tolerance_arcsec: 1.0,
              remote_arming: false}
  autocollimator: {port: /dev/ttyUSB1, baudrate: 115200, timeout_s: 1.0, line_format: elcomat}

axes:                       # mechanical stops are at ±12° / ±12° / ±32°: keep a margin
  roll: {limits_deg: [-10.0, 10.0], voltage_limit_V: 24.0}
  pitch: {limits_deg: [-10.0, 10.0], voltage_limit_V: 24.0}
  azimuth: {limits_deg: [-30.0, 30.0], voltage_limit_V: 24.0}
