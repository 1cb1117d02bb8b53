# Full state of the TED array, published by the driver once per control cycle.
# Per-segment arrays are flat, row-major: index = axis * segments_per_axis + segment.
# Per-axis arrays have length axes.

# Segment phase, tracked with hysteresis around the alloy's transformation temperatures.
uint8 PHASE_COLD = 0       # below Mf minus margin: martensite, relaxed
uint8 PHASE_HEATING = 1    # commanded hot, not yet above Af plus margin
uint8 PHASE_HOT = 2        # above Af plus margin: austenite, contracted
uint8 PHASE_COOLING = 3    # commanded cold, not yet below Mf minus margin
uint8 PHASE_FAULT = 4      # segment off: invalid readings, open or saturated channel

# Board status, one per axis.
uint8 BOARD_OK = 0         # readings arrive, outputs under control
uint8 BOARD_STALE = 1      # no complete readings within board_timeout: outputs zeroed
uint8 BOARD_FAULT = 2      # the board reports a fault (watchdog, over-current, ...)
uint8 BOARD_DISABLED = 3   # outputs disabled by the host (enable service) or the board

# Segment fault bits (segment_fault), any combination.
uint8 SEGMENT_FAULT_INVALID_SAMPLE = 1    # no valid Seebeck sample this cycle (ADC rail, NaN)
uint8 SEGMENT_FAULT_SATURATED = 2         # board reports ADC saturation on this channel
uint8 SEGMENT_FAULT_OPEN = 4              # board reports an open TED (no current when driven)
uint8 SEGMENT_FAULT_OVER_CURRENT = 8      # board tripped the channel on over-current
uint8 SEGMENT_FAULT_IMPLAUSIBLE = 16      # estimate outside the plausible range
uint8 SEGMENT_FAULT_OVER_TEMPERATURE = 32 # estimate at or above the temperature limit
uint8 SEGMENT_FAULT_STALE = 64            # the board of this axis is stale
uint8 SEGMENT_FAULT_STUCK = 128           # the Seebeck reading repeats bit for bit (stuck ADC)

# Stamp: time of the board readings this cycle acted on.
std_msgs/Header header

uint16 axes
uint16 segments_per_axis

# Control cycle counter since the driver started.
uint64 cycle

# True when the host enables the outputs (enable service).
bool enabled

# Temperature feedback in use: "dynamic", "static" or "reference".
string feedback

# Heat-exchanger temperature T_C from the thermocouple, degC (NaN if unavailable).
float32 heat_exchanger_c

# Per segment:
float32[] temperature_c          # the estimate, degC: the wire (estimator thermal) or eq. 23 (arx)
float32[] static_temperature_c   # steady-state estimate (seed eq. 5), degC
float32[] setpoint_c             # temperature setpoint the controller tracks, degC
float32[] seebeck_v              # undriven (Seebeck) voltage, V
float32[] current_a              # drive current during pulses (RMS over the driven time), A, >= 0
float32[] duty                   # commanded duty, signed -1..1, positive heats the SMA
uint8[] phase                    # PHASE_* constants
uint8[] segment_fault            # SEGMENT_FAULT_* bits, 0 = healthy
float32[] austenite_fraction     # estimated austenite fraction 0..1 (estimator thermal; NaN: arx)
float32[] temperature_sigma_c    # 1-sigma uncertainty of temperature_c, degC (estimator
                                 # thermal; NaN: arx): a floor, growing with the recent
                                 # motion of the TED face (core/estimation/uncertainty.py)

# Per axis:
uint8[] goal_hot_segments        # requested number of hot segments
uint8[] hot_segments             # segments currently in PHASE_HOT
uint8[] board_status             # BOARD_* constants
float32[] contraction            # estimated contraction: mean austenite fraction of the axis's
                                 # segments, the share of its full stroke (NaN: arx, or a
                                 # segment of the axis never estimated; a segment without a
                                 # reading keeps its last fraction)
