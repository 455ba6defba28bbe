# A block of consecutive base-strain samples from a whisker array.
#
# The array is sampled at sample_rate_hz (2 kHz on the paper's robot). Publishing one message per
# sample costs most of a core in rclpy, so samples travel in blocks (20 samples at 100 Hz by
# default; see the README's benchmark). Every sample of the stream reaches subscribers as part of
# exactly one block; first_sample_index lets a subscriber detect lost or repeated blocks.

std_msgs/Header header            # stamp: acquisition time of the first sample; frame_id: base_link

float64 sample_rate_hz            # [Hz] nominal sampling rate, > 0 (2000 on the paper's array)
uint64 first_sample_index         # running index of the first sample in this block (0, 1, ...)
uint16 num_whiskers               # whiskers per sample, W (4 on the paper's robot, up to 28)
uint16 num_samples                # samples in this block, S >= 1

# Strain at the whisker base, row-major [sample][whisker], S * W values each.
# Units: microstrain (1e-6, dimensionless). Zero is the calibrated resting value.
# horizontal: bending in the whisker's mounting plane, positive when the shaft is pushed
#             anticlockwise seen from above (towards +y of the whisker's own frame).
# vertical:   bending out of that plane, positive upwards.
# A value may be NaN only where the corresponding flag marks it invalid.
float32[] horizontal
float32[] vertical

# Per sample flags, S values (empty means all FLAG_OK).
uint8 FLAG_OK = 0
uint8 FLAG_INTERPOLATED = 1       # the driver filled a gap; not a measurement
uint8 FLAG_INVALID = 2            # no usable measurement (values are NaN)
uint8[] flags
