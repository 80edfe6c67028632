"""The consistency checker ``C(t, o, s, theta)`` of the data flywheel, one named check each.

``instruction`` (the slots the instruction expresses are ``s``), ``appearance`` (the target
is on the object the photo shows), ``cross_view`` (the views of a key share theta and the
model agrees across them), ``physical`` (theta is valid under the sensor profile),
``label_error`` (out-of-sample memories do not confidently disagree with theta) and
``knowledge`` (theta follows the canonical rules of the default world).
"""
