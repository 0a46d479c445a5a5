"""Design tools that read one whole scenario, above it: the in-contact force loop's linear analysis
(analysis.py: poles, frequency response, the largest stable sample period) and the gain tuner
(tuning.py: the gains `auto` leaves to it, from the built model and the analysis)."""
