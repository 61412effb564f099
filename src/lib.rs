//! auvspeed: the T-S fuzzy observer and state-driven speed switching of the paper, as a MAVLink companion.
