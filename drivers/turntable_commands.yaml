# Two-axis motion-simulation turntable: the ASCII command table (SPEC §4, paper Table 1).
#
# Read by the bench's driver (arssp_hil.drivers.serial_turntable) and by its virtual twin
# (arssp_hil.sim.serial_turntable); documented for whoever wires the real device in drivers/SERIAL.md.
# SCPI-like, in the style of Acutronic's ACUTROL: one command per line, numbered axes, `?` for queries.
#
# Every line the bench sends gets exactly one reply line: a query answers its value(s), a setting
# answers `ok`, a refused or malformed line answers `error`. Templates are Python format strings:
# the first word of `send` is the keyword the device dispatches on; the `{fields}` after it are the
# arguments, comma-separated; reply fields are split at the template's literal separators.
name: turntable
model: two-axis motion-simulation turntable (ACUTROL-style command set)
encoding: ascii
terminator: "\n"            # both directions; the device also accepts "\r\n"
max_line_bytes: 128         # a longer line is discarded and answered with error 101
framing: 8N1                # data bits, parity (N/E/O), stop bits; baud rate from the profile

# Axis numbers on the wire. The outer axis carries the inner one; the bench's base attitude is the
# Y(roll, outer)–X(pitch, inner)–Z sequence, so the table's angles are the base angles [roll, pitch, 0].
axes:
  1: roll       # outer axis
  2: pitch      # inner axis

# Axis modes (wire word → meaning).
#   OFF   no demand: the axis brakes to rest at the acceleration limit and holds there (power-up state)
#   POS   position demand, reached on a trapezoidal profile at the slew rate (VLIM) and max acceleration
#   RATE  rate demand, reached at max acceleration; the axis brakes to a stop at its angle limit
#   SINE  sine about the position the axis had when SINE was commanded (amplitude, frequency)
modes: ["OFF", "POS", "RATE", "SINE"]   # quoted: YAML 1.1 reads a bare OFF as false

# Limits per axis (paper Table 1: both axes alike). The driver checks every demand against these
# before sending it; the device refuses one beyond them with error 200 naming the limit.
limits:
  angle_deg: 45.0             # range of motion ±45°
  max_rate_deg_s: 90.0        # maximum angular velocity (Table 1: ≥ 90°/s; the twin's is exactly 90)
  min_rate_deg_s: 0.01        # minimum angular velocity (≤ 0.01°/s): a non-zero rate below it is refused
  accel_deg_s2: 150.0         # angular acceleration
  accuracy_arcsec: 15.0       # rotation accuracy ±15″: true angle vs. the angle the table reports
  in_position_deg: 0.0001     # POS mode: in position when within this of the demand and at rest

# Per-axis status word returned by STAT? (decimal integer): bit number → meaning.
status_bits:
  enabled: 0          # mode is not OFF
  in_position: 1      # POS mode, within in_position_deg of the demand and at rest
  moving: 2           # the axis's motion (its profiled rate) not zero; a servo's hold jitter at rest
                      # does not set it (the bench's still-base decision relies on that, docs/control.md)
  at_limit: 3         # at the ±angle_deg end of travel
  interlock_open: 4   # the safety interlock is open: no motion allowed

# What a reply may report: every number a reply field carries lies in its range here ([low, high],
# inclusive, in the field's unit), a `bits` status word sets only bits of `status_bits`, a `mode` is
# exactly one of `modes` and a `state` exactly OPEN or CLOSED. The ranges are Table 1's: the range of
# motion, and for rate and acceleration, which Table 1 gives only as "at least", a ceiling no table of
# this class reaches (set it to your table's maximum). A reply outside is no reading: the driver
# resends the command (up to `retries` times), then raises ProtocolViolation naming port, command
# and reply. Every float field of a reply template must have a range here.
readings:
  angle_deg: [-45.0, 45.0]          # POS?: the encoder within the ±45° range of motion
  rate_deg_s: [-1000.0, 1000.0]     # RATE?: up to the ceiling (Table 1: ≥ 90°/s; the twin's is 90)
  min_deg: [-45.0, 45.0]            # LIM?: travel limits inside the range of motion, min below max
  max_deg: [-45.0, 45.0]
  max_rate_deg_s: [90.0, 1000.0]    # LIM?: Table 1's at least 90°/s, up to the ceiling
  accel_deg_s2: [150.0, 10000.0]    # LIM?: Table 1's 150°/s², up to the ceiling

# Argument and reply field types, and their grammar in a reply: float (a decimal number, optionally
# with an exponent: 12.5, -0.5, 1.5E+01; degrees, deg/s or Hz as the name says), int (decimal digits,
# optionally signed), word (one of a fixed set: the modes, or OPEN/CLOSED; exact, upper case), text
# (printable ASCII, no line breaks).
fields:
  axis: int
  mode: word
  angle_deg: float
  rate_deg_s: float
  amplitude_deg: float
  frequency_hz: float
  state: word
  bits: int
  min_deg: float
  max_deg: float
  max_rate_deg_s: float
  accel_deg_s2: float
  maker: text
  model: text
  serial: text
  firmware: text
  code: int
  message: text

commands:
  identify:      {send: "*IDN?", reply: "{maker},{model},{serial},{firmware}"}
  set_mode:      {send: "MODE {axis},{mode}", reply: ok}
  get_mode:      {send: "MODE? {axis}", reply: "{mode}"}
  position:      {send: "POS {axis},{angle_deg:.6f}", reply: ok}       # POS mode only
  rate:          {send: "RATE {axis},{rate_deg_s:.6f}", reply: ok}     # RATE mode only
  sine:          {send: "SINE {axis},{amplitude_deg:.6f},{frequency_hz:.6f}", reply: ok}  # SINE mode only
  slew_rate:     {send: "VLIM {axis},{rate_deg_s:.6f}", reply: ok}     # POS-mode slew rate (power-up: max)
  read_position: {send: "POS? {axis}", reply: "{angle_deg}"}
  read_rate:     {send: "RATE? {axis}", reply: "{rate_deg_s}"}
  read_status:   {send: "STAT? {axis}", reply: "{bits}"}
  read_limits:   {send: "LIM? {axis}", reply: "{min_deg},{max_deg},{max_rate_deg_s},{accel_deg_s2}"}
  interlock:     {send: "ILK {state}", reply: ok}                      # state OPEN or CLOSE
  read_interlock: {send: "ILK?", reply: "{state}"}                     # OPEN or CLOSED
  stop:          {send: "STOP", reply: ok}                             # every axis to OFF (brake, hold)

interlock_words: {open: OPEN, close: CLOSE, closed: CLOSED}
power_up_interlock: OPEN    # the operator (or the bench) must close it before any motion

ok: "OK"
error: "ERR {code},{message}"
errors:
  100: unknown command
  101: bad arguments
  102: unknown axis
  200: demand beyond limit
  201: interlock open
  202: axis not in the mode this demand needs
