# NORMAT5000 two-axis photoelectric autocollimator: the line format (SPEC §4, paper Table 2).
#
# Read by the bench's driver (arssp_hil.drivers.serial_autocollimator) and by its virtual twin
# (arssp_hil.sim.serial_autocollimator); documented in drivers/SERIAL.md. The real instrument's
# protocol is not public: this is an ELCOMAT-style ASCII line protocol of our own. The profile key
# `devices.autocollimator.line_format` names the entry under `formats` the bench speaks, so another
# instrument's format is a new entry here and a profile change, not a code change.
name: autocollimator

formats:
  elcomat:
    encoding: ascii
    command_terminator: "\r"      # the instrument also accepts "\r\n" and "\n"
    line_terminator: "\r\n"
    max_line_bytes: 64            # a longer run of bytes without a terminator is garbage
    framing: 8N1
    # One-letter commands. Only `info` and `single` are answered at once; `continuous` starts the
    # stream (one measurement line per measuring period), `stop` ends it, without a reply.
    commands:
      single: "r"
      continuous: "a"
      stop: "s"
      info: "i"
    # A measurement line: `type status x y`, X and Y in arcseconds (mirror tilt), 0.01″ resolution.
    measurement: "{type} {status} {x_arcsec:+08.2f} {y_arcsec:+08.2f}"
    info: "INFO {model},{serial},{firmware},{focal_length_mm},{rate_hz}"
    types: {single: 1, continuous: 2}
    # Status: 0 valid; 1 the spot is seen but outside the accuracy range (reading not to spec);
    # 2 no signal (beyond the acquisition range, or the beam is lost): X and Y are sent as zero.
    status: {0: valid, 1: outside accuracy range, 2: no signal}
    valid_status: [0]

# The instrument (paper Table 2), per axis. The twin models these; the driver reads the rate.
instrument:
  model: NORMAT5000
  rate_hz: 25.0                   # measuring frequency (one line every 40 ms in continuous mode)
  accuracy_range_arcsec: 1000.0   # ±: the 2000″ × 2000″ accuracy-index range
  acquisition_range_arcsec: 1500.0  # ±: the 3000″ × 3000″ signal acquisition range
  # Precision: within ±limit the reading's error stays within ±bound (limit, bound in arcsec).
  precision_bands_arcsec: [[10.0, 0.1], [20.0, 0.2], [1000.0, 0.5]]
  resolution_arcsec: 0.01
  repeatability_arcsec: 0.04      # taken as the ±2σ spread of repeated readings at a fixed angle
  focal_length_mm: 300

# What the bench's driver makes of a line in the measurement format whose reading is impossible: x or
# y beyond the ±acquisition range whatever the status ("no signal" sends zeros), or a number that is
# not the template's (sign, digits, the point and two decimals: the 0.01″ resolution). Such a line is
# no reading — never a sample — and is counted (`bad_readings`); `in_a_row` of them in a row, or
# `in_window` among the last `window_lines` measurement lines, raise a ProtocolViolation. A line whose
# status says "outside accuracy range" or "no signal" is a reading, flagged invalid, not a violation.
bad_readings:
  in_a_row: 3           # 0.12 s of the 25 Hz stream: a failing instrument, not one bit error
  in_window: 5
  window_lines: 250     # 10 s of the stream
