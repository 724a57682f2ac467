# Parameters of button_node (defaults; the node declares the same values).
button_node:
  ros__parameters:
    backend: "gpiod"         # gpiod (Raspberry Pi, libgpiod v2) | sim (~/sim_line, sensor_msgs/Joy)
    sim_button_index: 0      # sim: buttons[index] of the Joy message is the line's level
    chip: "/dev/gpiochip0"   # 40-pin header of a Raspberry Pi 4/5 on current kernels
    line: "17"               # offset (BCM number) or line name, e.g. "GPIO17"
    active_low: true         # button between the pin and GND ...
    bias: "pull_up"          # ... with the internal pull-up: as_is | disabled | pull_up | pull_down
    debounce_s: 0.03         # kernel and software debounce
    long_press_s: 1.0        # held at least this long: long press (start/stop path)
    max_press_s: 10.0        # held longer: rejected (stuck button)
    poll_period_s: 0.02      # how often pending edges are read (timestamps are the kernel's)
    reopen_period_s: 2.0     # retry period when the chip cannot be opened
    frame_id: ""
