"""Strain-template surface-angle classification (Fox et al. 2012, section II-G)."""
