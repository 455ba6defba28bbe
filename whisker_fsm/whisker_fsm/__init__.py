"""The exploration finite state machine of Fox et al. 2012 (FWD_1, HIT_1, FWD_2, HIT_2, ABORT, BACK, TURN)."""
