# One temperature per segment of the array, in degrees Celsius.
#
# Used for the driver's dynamic estimate (`temperature`), for manual setpoints
# (`setpoint_override`, NaN = not overridden) and for the simulator's thermocouples
# (`reference_temperature`, the truth).

# Stamp: the time of the board readings the values belong to. frame_id: the array's frame.
std_msgs/Header header

# Array shape: number of tendon axes (12 on the hand) and segments per axis (8).
uint16 axes
uint16 segments_per_axis

# Flat, row-major: index = axis * segments_per_axis + segment; length axes * segments_per_axis.
# NaN marks a segment without a valid value.
float32[] temperature_c
