# A press of the button on the pole.

# header.stamp: host time of the release of the button.
std_msgs/Header header

uint8 SHORT_PRESS=0
uint8 LONG_PRESS=1
# SHORT_PRESS measures a static point; LONG_PRESS starts or stops a path.
uint8 kind
# How long the button was held down, s.
float64 duration_s
