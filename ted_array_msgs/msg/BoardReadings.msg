# Raw readings of every board for one estimation cycle, as the driver received and
# decimated them: what offline calibration (the `calibrate` tool) fits the models to.
# Per-segment arrays are flat, row-major: index = axis * segments_per_axis + segment.

# Stamp: the time the readings of this cycle were complete.
std_msgs/Header header

uint16 axes
uint16 segments_per_axis

# Estimation rate the readings are decimated to, Hz (the identified coefficients depend on it).
float32 rate_hz

# Control cycle counter since the driver started.
uint64 cycle

# Heat-exchanger temperature T_C, degC (NaN if unavailable).
float32 heat_exchanger_c

# Per segment, averaged by the boards over the cycle:
float32[] seebeck_v      # undriven (Seebeck) voltage V_S, V; NaN = no valid sample
float32[] current_a      # drive current during pulses (RMS over the driven time), A, >= 0
float32[] duty           # duty the TED actually received, signed -1..1
float32[] joule_a2       # P = i^2 * |duty|, A^2 (the seed's eq. 4 and 5 input)
float32[] peltier_w      # Q = i * duty * V_S, W: the Peltier work, the other heat into the plate
uint8[] valid            # 1 = reading valid this cycle, 0 = invalid (stale, saturated, missing)
