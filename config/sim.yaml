# Parameters of the simulator node (`ros2 run ted_array_driver sim`).
# Defaults the node declares; override with --ros-args -p name:=value or --params-file.
/**:
  ros__parameters:
    can_interface: virtual        # virtual (one process), udp_multicast (test namespace), socketcan (vcan)
    can_channel: ted_array        # python-can channel
    can_fd: false                 # CAN FD profile
    axes: 12                      # boards simulated
    seed: 1                       # random seed: spread and noise; the run is deterministic given it
    spread: 0.1                   # per-segment manufacturing spread, fraction (about +-10%)
    rate_factor: 1.0              # simulated seconds per wall-clock second (1.0 = real time)
    truth_rate_hz: 50.0           # reference_temperature and truth publishing rate (sim time)
    reference_noise_c: 0.05       # rms noise of the reference thermocouples, degC
    # Fault injection at start (more at run time with the inject_fault service)
    silent_boards: [-1]           # boards that never send; [-1] = none (ROS has no empty typed list)
    drop_probability: 0.0         # board frames lost
    duplicate_probability: 0.0    # board frames sent twice
    reorder_probability: 0.0      # board frames held back behind later ones
    corrupt_probability: 0.0      # board frames with a flipped bit
    latency_s: 0.0                # added latency of every board frame, s
