# Parameters of the driver node (`ros2 run ted_array_driver driver`).
# These are the defaults the node declares; override with --ros-args -p name:=value or
# --params-file. Descriptions and valid ranges: `ros2 param describe`, or
# ted_array_driver/core/config.py (DRIVER_PARAMS), or the README's parameter table.
/**:
  ros__parameters:
    # CAN bus (read-only: restart to change)
    can_interface: virtual      # socketcan on the robot; virtual / udp_multicast against the sim
    can_channel: ted_array      # can0 on the robot
    can_bitrate: 1000000        # nominal bitrate, bit/s
    can_data_bitrate: 5000000   # CAN FD data-phase bitrate, bit/s
    can_fd: false               # CAN FD profile (48-byte reports at 200 Hz)
    # Array and estimation
    axes: 12                    # boards on the bus, one per tendon
    estimation_rate_hz: 50.0    # the seed's 50 Hz; 200 Hz supported (CAN FD)
    calibration_file: ''        # per-segment calibration YAML; '' = the seed's values
    estimator: thermal          # thermal (eq. 23, then the wire's lag and latent heat) | arx (eq. 23)
    heat_exchanger_board: 0     # the board wired to the heat-exchanger thermocouple
    max_hold_s: 0.1             # bridge reading gaps up to this long with the model
    board_timeout_s: 0.1        # no data for this long: the board is stale, its outputs zeroed
    # Control
    feedback: dynamic           # dynamic (eq. 23) | static (eq. 5) | reference (topic)
    kp_per_c: 0.08              # proportional gain, duty per degC
    ki_per_c_s: 0.0             # integral gain; 0 = the seed's proportional law
    heat_duty_limit: 0.85       # largest heating duty
    cool_duty_limit: 0.85       # largest cooling duty
    max_temp_c: 110.0           # no heating at or above, degC
    min_temp_c: 5.0             # no cooling at or below, degC
    # Segmented binary control
    strategy: standby           # standby | naive
    mf_c: 42.0                  # alloy transformation temperatures, degC
    ms_c: 52.0
    as_c: 68.0
    af_c: 78.0
    phase_margin_c: 3.0         # hot above Af + margin, cold below Mf - margin
    hot_setpoint_c: 90.0        # target while heating
    cold_setpoint_c: 32.0       # target while cooling
    standby_margin_c: 5.0       # idle hot at Ms + margin, idle cold at As - margin
    phase_dwell_s: 0.3          # beyond a threshold this long before hot/cold (an estimate without a sigma)
    phase_sigma: 2.0            # where the estimate has a sigma: beyond it by this many, no dwell
    # ROS interface
    start_enabled: true         # outputs enabled on activation (else wait for the enable service)
    autostart: true             # configure + activate at start; false: wait for a lifecycle manager
    action_timeout_s: 30.0      # default set_tendons timeout, s
    frame_id: ted_array
