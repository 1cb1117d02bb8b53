# Ground truth of the simulator, for tests and evaluation only (a real hand has no such topic).
# Per-segment arrays are flat, row-major: index = axis * segments_per_axis + segment.

std_msgs/Header header

uint16 axes
uint16 segments_per_axis

# Simulated time since the simulator started, s.
float64 sim_time_s

# True heat-exchanger (brass plate) temperature, degC.
float32 heat_exchanger_c

# Per segment:
float32[] sma_temperature_c      # SMA wire temperature, degC
float32[] ted_top_c              # TED surface under the wire, degC
float32[] austenite_fraction     # 0 (martensite) .. 1 (austenite)
float32[] applied_duty           # duty the emulated boards applied in the last PWM period

# Per axis:
float32[] displacement_m         # tendon contraction from the segments' austenite fractions, m
uint8[] board_flags              # the boards' STATUS flags now (docs/protocol.md, BoardFlag)
