"""The exploration state machine of Fox et al. 2012, II-C (FWD_1, HIT_1, ... TURN)."""
