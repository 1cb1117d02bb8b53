# Per-tendon goals: how many of a tendon's segments shall be hot (austenite, contracted).
# Parallel arrays of equal length; a message may name any subset of the tendons, the others
# keep their goals. A message with an axis out of range, a count above segments_per_axis or
# arrays of unequal length is rejected whole.

std_msgs/Header header

# Tendon axis index, 0 .. axes - 1.
uint8[] axis

# Number of hot segments wanted on that axis, 0 .. segments_per_axis.
uint8[] hot_segments
